//! Built as a `staticlib` with its own `#[panic_handler]`: if `urs-core` or any of its
//! dependencies pulled in `std`, this fails with E0152 (duplicate `panic_impl`).
#![no_std]

#[cfg(feature = "prove-detection")]
extern crate std;

use urs_core::{network, Config, FrameShape};

#[no_mangle]
pub extern "C" fn urs_guard_default_macs() -> u64 {
    network::total_macs(&Config::DEFAULT, &FrameShape::new(320, 240))
}

#[panic_handler]
fn panic(_info: &core::panic::PanicInfo) -> ! {
    loop {}
}
