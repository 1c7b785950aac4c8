//! Minimal semihosting (Arm `bkpt 0xab`; RISC-V `slli/ebreak/srai`): console output through
//! `:tt` and `SYS_EXIT_EXTENDED`, which carries any exit code to QEMU
//! (`-semihosting-config enable=on,target=native`).

const SYS_OPEN: usize = 0x01;
const SYS_WRITE: usize = 0x05;
const SYS_EXIT_EXTENDED: usize = 0x20;
const ADP_STOPPED_APPLICATION_EXIT: usize = 0x2_0026;

/// One semihosting call: operation `op`, parameter (usually a pointer to a block) `arg`.
#[cfg(target_arch = "arm")]
fn call(op: usize, arg: usize) -> usize {
    let r;
    // SAFETY: the semihosting trap reads only the parameter block `arg` points to, which
    // the callers keep alive across the call; without a debugger attached it would be a
    // HardFault, and these binaries only run under QEMU with semihosting enabled.
    unsafe { core::arch::asm!("bkpt #0xab", inout("r0") op => r, in("r1") arg, options(nostack, preserves_flags)) };
    r
}

#[cfg(target_arch = "riscv32")]
fn call(op: usize, arg: usize) -> usize {
    let r;
    // SAFETY: as for Arm; the three-instruction sequence must be uncompressed and must not
    // straddle a page, hence `norvc` and the alignment.
    unsafe {
        core::arch::asm!(
            ".balign 16",
            ".option push",
            ".option norvc",
            "slli x0, x0, 0x1f",
            "ebreak",
            "srai x0, x0, 7",
            ".option pop",
            inout("a0") op => r,
            in("a1") arg,
            options(nostack, preserves_flags)
        )
    };
    r
}

/// The host console (`:tt` opened for writing).
pub struct Console(usize);

impl Console {
    pub fn open() -> Console {
        let name = b":tt\0";
        let block = [name.as_ptr() as usize, 4 /* "w" */, 3];
        Console(call(SYS_OPEN, block.as_ptr() as usize))
    }
}

impl core::fmt::Write for Console {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        let block = [self.0, s.as_ptr() as usize, s.len()];
        // Returns the number of bytes NOT written.
        if call(SYS_WRITE, block.as_ptr() as usize) == 0 { Ok(()) } else { Err(core::fmt::Error) }
    }
}

pub fn exit(code: u32) -> ! {
    let block = [ADP_STOPPED_APPLICATION_EXIT, code as usize];
    call(SYS_EXIT_EXTENDED, block.as_ptr() as usize);
    loop {
        core::hint::spin_loop();
    }
}
