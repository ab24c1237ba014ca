//! Cortex-M4 four rows against one vector (the fully connected layers, the Conv1d and every
//! unpaired pixel): [`dot4`] in one assembly function's loop instead of two calls of the two-row
//! `dot2`. Per group of four activations (the `(p0, p2)`, `(p1, p3)` words of `prepare`'s
//! layout, by one `LDM`) and each of four rows: 1 weight word, 2 `SXTB16`, 2 `SMLAD`; 21
//! instructions per 16 MACs where `dot2` takes 24, two groups per loop pass. A function of its own (`global_asm!`), so that
//! all of r0-r12 and lr are its own (r6, r7 are not available to `asm!`): the cursor and
//! its end, 4 row cursors, 4 sums, 2 activations and 2 temporaries. Must equal the scalar
//! wrapping sums (the embedded check's kernel self-test compares the kernels on the device).

/// What [`dot4_asm`] reads, in the order of its `LDM`.
#[repr(C)]
struct Dot4Args {
    p: *const i16,
    end: *const i16,
    w: [*const i8; 4],
}

/// `Isa::dot4` over the vector's leading pairs of groups (`p` laid out by `prepare`): returns
/// the four sums and how many activations they cover (a multiple of 8; 0 when there is no
/// pair of groups or `p` is not word-aligned, which `LDM` needs, and then nothing was read).
#[inline(always)]
pub(super) fn dot4_pairs(p: &[i16], w: [&[i8]; 4]) -> ([i32; 4], usize) {
    let n = p.len();
    let done = n / 8 * 8;
    if done == 0 || !(p.as_ptr() as usize).is_multiple_of(4) {
        return ([0; 4], 0);
    }
    let w = w.map(|r| &r[..done]);
    let args = Dot4Args {
        p: p.as_ptr(),
        end: p[done..].as_ptr(),
        w: w.map(|r| r.as_ptr()),
    };
    let mut out = [0i32; 4];
    // SAFETY: `dot4_asm` reads `args`, the `done` i16 of `p` from `args.p` (word-aligned,
    // checked) to `args.end` (`done` a non-zero multiple of 8, so the cursor, 8 i16 a pass,
    // meets the end exactly) and the first `done` bytes of each row (sliced above), and writes
    // the four sums to `out` (word-aligned, 16 bytes). It restores every callee-saved
    // register.
    unsafe { dot4_asm(&args, &mut out) };
    (out, done)
}

/// One group of four activations (r10, r11) against row `$q` into sum `$s`.
macro_rules! row {
    ($q:literal, $s:literal) => {
        concat!(
            "ldr r12, [",
            $q,
            "], #4\n",
            "sxtb16 lr, r12\n",
            "sxtb16 r12, r12, ror #8\n",
            "smlad ",
            $s,
            ", r10, lr, ",
            $s,
            "\n",
            "smlad ",
            $s,
            ", r11, r12, ",
            $s,
            "\n",
        )
    };
}

/// One group against the four rows (r2-r5) into the sums (r6-r9).
macro_rules! group4 {
    () => {
        concat!(
            "ldm r0!, {{r10, r11}}\n",
            row!("r2", "r6"),
            row!("r3", "r7"),
            row!("r4", "r8"),
            row!("r5", "r9"),
        )
    };
}

// A function of its own in `global_asm!` (not a naked function, stable only after this
// crate's minimum Rust version), called through the C ABI.
core::arch::global_asm!(
    ".pushsection .text.reins_arm_dot4,\"ax\",%progbits",
    ".globl reins_arm_dot4",
    ".p2align 2",
    ".type reins_arm_dot4,%function",
    ".thumb_func",
    "reins_arm_dot4:",
    "push {{r1, r4, r5, r6, r7, r8, r9, r10, r11, lr}}",
    "mov r12, r0",
    "ldm r12, {{r0, r1, r2, r3, r4, r5}}",
    "movs r6, #0",
    "movs r7, #0",
    "mov r8, #0",
    "mov r9, #0",
    "2:",
    group4!(),
    group4!(),
    "cmp r0, r1",
    "bne 2b",
    "ldr r1, [sp]",
    "stm r1, {{r6, r7, r8, r9}}",
    "pop {{r1, r4, r5, r6, r7, r8, r9, r10, r11, pc}}",
    ".size reins_arm_dot4, . - reins_arm_dot4",
    ".popsection",
);

extern "C" {
    /// The loop of [`dot4_pairs`]: `args` in r0, `out` in r1 (kept on the stack).
    #[link_name = "reins_arm_dot4"]
    fn dot4_asm(args: *const Dot4Args, out: *mut [i32; 4]);
}
