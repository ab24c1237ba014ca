//! reins on a Cortex-M4: runs the embedded policy over the embedded input sequence and
//! prints, over semihosting, one `step N <decision>` line per step in exactly the format of
//! the host's `embedded_host` example, so the two outputs can be diffed.
//!
//! Lines starting with `#` are measurements, not decisions. Instruction counts come from
//! SysTick: under `-icount shift=0` QEMU's virtual clock advances 1 ns per instruction and
//! SysTick counts that clock (at the board's 25 MHz), so ticks are proportional to
//! instructions. Rather than trust the ratio, the firmware calibrates it first on a loop of
//! a known instruction count (`subs` + `bne`, 2 instructions per iteration).
#![no_std]
#![no_main]

use core::arch::asm;
use core::panic::PanicInfo;

use cortex_m::peripheral::{syst::SystClkSource, SYST};
use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::{debug, hprintln};
use runtime::{Policy, FRAME_BYTES, SCALARS};

mod selftest;

static POLICY: &[u8] = include_bytes!(env!("REINS_POLICY"));
static INPUTS: &[u8] = include_bytes!(env!("REINS_INPUTS"));

/// One input record: a frame, then five f32 LE scalars.
const RECORD: usize = FRAME_BYTES + 4 * SCALARS;
/// Arena reserved for the policy (the file says how much of it it needs): the issue's
/// 64 KiB budget, so a policy that needs more fails here loudly.
const ARENA_BYTES: usize = 64 * 1024;
/// Stack below the entry point's frame painted to measure the high-water mark.
const STACK_PAINT: usize = 96 * 1024;
const PAINT: u32 = 0xDEAD_BEEF;
/// Most steps measured (the fixture has fewer).
const MAX_STEPS: usize = 128;
/// Rounds of the kernel self-test (each a case of every kind and type pair).
const SELFTEST_ROUNDS: usize = 40;
/// Iterations of the calibration loop.
const CAL_ITERS: u32 = 1_000_000;

static mut ARENA: [u8; ARENA_BYTES] = [0; ARENA_BYTES];

/// SysTick ticks elapsed between two readings of the 24-bit down-counter.
fn ticks(start: u32, end: u32) -> u64 {
    (start.wrapping_sub(end) & 0x00FF_FFFF) as u64
}

fn fail(msg: core::fmt::Arguments) -> ! {
    hprintln!("FAIL {}", msg);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

#[entry]
fn main() -> ! {
    let mut cp =
        cortex_m::Peripherals::take().unwrap_or_else(|| fail(format_args!("peripherals taken")));
    let syst = &mut cp.SYST;
    syst.set_clock_source(SystClkSource::Core);
    syst.set_reload(0x00FF_FFFF);
    syst.clear_current();
    syst.enable_counter();

    // Calibration: CAL_ITERS iterations of 2 instructions.
    let t0 = SYST::get_current();
    // SAFETY: a register-only countdown loop; touches no memory and clobbers only flags.
    unsafe {
        asm!("1:", "subs {n}, {n}, #1", "bne 1b", n = inout(reg) CAL_ITERS => _, options(nomem, nostack));
    }
    let cal_ticks = ticks(t0, SYST::get_current()).max(1);
    let cal_instr = 2 * CAL_ITERS as u64;
    hprintln!(
        "# calibration: {} instructions = {} SysTick ticks",
        cal_instr,
        cal_ticks
    );

    // The fast kernels against the reference on this CPU (before the paint: its buffers
    // are not the policy's stack).
    match selftest::run(&mut selftest::Rng::new(1), SELFTEST_ROUNDS) {
        Ok(n) => hprintln!(
            "# kernel self-test: {} random cases identical to the reference",
            n
        ),
        Err((kind, s, types)) => fail(format_args!(
            "kernel self-test: {kind:?} {types} {s:?} differs from the reference"
        )),
    }

    // Paint the unused stack below this frame, to find how deep the policy goes.
    let sp = cortex_m::register::msp::read() as usize;
    let paint_lo = sp - STACK_PAINT;
    paint(paint_lo, sp);

    // SAFETY: the only reference ever made to ARENA, taken once on the only thread.
    let arena = unsafe { &mut *core::ptr::addr_of_mut!(ARENA) };
    let mut policy = Policy::new(POLICY, arena).unwrap_or_else(|e| fail(format_args!("{e}")));
    // Loading (the file's validation) and stepping are measured apart: painted again, the
    // region then shows what the steps alone use.
    hprintln!(
        "# stack used below main by Policy::new: {} bytes",
        sp - deepest(paint_lo, sp)
    );
    paint(paint_lo, sp);
    let header = &policy.file().header;
    hprintln!(
        "# policy: {} ({} bytes, crc {:#010x}), arena {} bytes, {} MACs per step",
        header.provenance.label,
        POLICY.len(),
        policy.file().crc,
        header.arena_bytes,
        header.macs_per_step
    );

    let mut counts = [0u64; MAX_STEPS];
    // Per op, the fewest and most ticks over the steps after the first (the cost check
    // names the ops whose cost moves with the input).
    let mut op_lo = [u64::MAX; 64];
    let mut op_hi = [0u64; 64];
    let mut n = 0;
    for (i, rec) in INPUTS.chunks_exact(RECORD).take(MAX_STEPS).enumerate() {
        let (frame, sc) = rec.split_at(FRAME_BYTES);
        let Ok(frame) = <&[u8; FRAME_BYTES]>::try_from(frame) else {
            fail(format_args!("record {i}"))
        };
        let mut scalars = [0f32; SCALARS];
        for (s, b) in scalars.iter_mut().zip(sc.chunks_exact(4)) {
            *s = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        let t = SYST::get_current();
        let mut last = t;
        let mut per_op = [0u64; 64];
        let d = policy.step_observed(frame, &scalars, |op| {
            let now = SYST::get_current();
            if let Some(slot) = per_op.get_mut(op) {
                *slot = ticks(last, now);
            }
            last = now;
        });
        let dt = ticks(t, SYST::get_current());
        if i > 0 {
            for (k, &t) in per_op.iter().enumerate() {
                op_lo[k] = op_lo[k].min(t);
                op_hi[k] = op_hi[k].max(t);
            }
        }
        // The first step (which fills the history and computes every Conv1d row) and the
        // second (what every later one costs: the Conv1d rows carry over), op by op.
        if i <= 1 {
            for (op, t) in per_op
                .iter()
                .enumerate()
                .take(policy.file().header.op_count as usize)
            {
                hprintln!("# op {} instructions {} in step {}", op, t * cal_instr / cal_ticks, i);
            }
        }
        counts[i] = dt * cal_instr / cal_ticks;
        n = i + 1;
        hprintln!("step {} {}", i, d);
    }
    hprintln!(
        "# stack used below main by the steps: {} bytes",
        sp - deepest(paint_lo, sp)
    );
    if n > 1 {
        for k in 0..policy.file().header.op_count as usize {
            if op_hi[k] > op_lo[k] + 1 {
                hprintln!(
                    "# op {} varies: {}..{} instructions",
                    k,
                    op_lo[k] * cal_instr / cal_ticks,
                    op_hi[k] * cal_instr / cal_ticks
                );
            }
        }
    }
    let c = &mut counts[..n];
    for (i, v) in c.iter().enumerate() {
        hprintln!("# step {} instructions {}", i, v);
    }
    c.sort_unstable();
    if n > 0 {
        hprintln!(
            "# instructions per step: min {} median {} max {}",
            c[0],
            c[n / 2],
            c[n - 1]
        );
    }
    debug::exit(debug::EXIT_SUCCESS);
    loop {
        cortex_m::asm::wfi();
    }
}

/// Paints `[lo, sp - 256)` with the marker.
#[inline(never)]
fn paint(lo: usize, sp: usize) {
    for a in (lo..sp - 256).step_by(4) {
        // SAFETY: [lo, sp - 256) is RAM below the live stack (the stack grows down from the
        // top of the 4 MiB SSRAM; .data/.bss sit at its bottom, far below), below every live
        // frame (this function's own sits above `lo` and below `sp`, within the 256 bytes
        // kept clear); word-aligned volatile writes of a marker.
        unsafe { core::ptr::write_volatile(a as *mut u32, PAINT) };
    }
}

/// The lowest address in `[lo, sp - 256)` whose marker was overwritten (`sp - 256` if none).
#[inline(never)]
fn deepest(lo: usize, sp: usize) -> usize {
    for a in (lo..sp - 256).step_by(4) {
        // SAFETY: reads of the region `paint` painted (still RAM, still below the stack top).
        if unsafe { core::ptr::read_volatile(a as *const u32) } != PAINT {
            return a;
        }
    }
    sp - 256
}

#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    fail(format_args!("hard fault at pc {:#010x}", ef.pc()))
}

#[panic_handler]
fn panic(info: &PanicInfo) -> ! {
    fail(format_args!("panic: {info}"))
}
