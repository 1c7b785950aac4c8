//! A `static` that hands out one `&'static mut` to its contents, once: the arena and the
//! output buffers live in `.bss` without `static mut`.

use core::cell::UnsafeCell;
use core::sync::atomic::{AtomicBool, Ordering};

pub struct StaticCell<T> {
    value: UnsafeCell<T>,
    taken: AtomicBool,
}

// SAFETY: the only access to `value` is the one `&mut` that `take` hands out, at most once
// (the atomic swap decides who gets it), so no two references to it ever coexist.
unsafe impl<T: Send> Sync for StaticCell<T> {}

impl<T> StaticCell<T> {
    pub const fn new(value: T) -> StaticCell<T> {
        StaticCell { value: UnsafeCell::new(value), taken: AtomicBool::new(false) }
    }

    /// The contents, the first time; `None` ever after.
    pub fn take(&'static self) -> Option<&'static mut T> {
        if self.taken.swap(true, Ordering::AcqRel) {
            None
        } else {
            // SAFETY: first and only taker (see the `Sync` impl).
            Some(unsafe { &mut *self.value.get() })
        }
    }
}

/// A 16-byte aligned byte array (the engine's arena alignment).
#[repr(C, align(16))]
pub struct Aligned<const N: usize>(pub [u8; N]);

impl<const N: usize> Aligned<N> {
    pub const fn zeroed() -> Aligned<N> {
        Aligned([0; N])
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    #[test]
    fn lends_once() {
        static C: StaticCell<Aligned<64>> = StaticCell::new(Aligned::zeroed());
        let a = C.take().expect("first take");
        assert_eq!(a.0.as_ptr() as usize % 16, 0);
        a.0[3] = 7;
        assert!(C.take().is_none());
        assert_eq!(a.0[3], 7);
    }
}
