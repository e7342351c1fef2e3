//! bas-runtime on an emulated Cortex-M4F (QEMU `mps2-an386`).
//!
//! For every blob in `blobs/manifest.txt` (embedded by `build.rs`) the firmware loads the
//! policy, runs `decide` on every committed state with an unlimited budget through the
//! DWT cycle counter, and again with the budget for 3 queries through a `SimCounter`
//! (the anytime path, deterministic on any counter), and prints each result on one line
//! of semihosting output:
//!
//! ```text
//! FW <entries>                          header
//! B <blob> <name> <len>                 a blob loaded
//! R <blob> <state> <mode> <bits> <queries> <truncated> <n> <a0> .. <an-1>
//!                                       one decision; mode `u` (unlimited) or `b3`;
//!                                       actions as the hex bits of `f32::to_bits`
//! S <blob> <bytes>                      peak stack of `decide` over this blob's states
//! E <message>                           a failure (the exit status is then non-zero)
//! DONE <decisions>                      the end; exit status 0
//! ```
//!
//! Each unlimited decision is bracketed by two calls of [`bas_mark`], whose address the
//! instruction-counting QEMU plugin (`tools/qemu/insn_count.c`) watches: the k-th pair of
//! marks after the first (calibration) pair is the k-th `R .. u` line.

#![no_std]
#![no_main]

use core::fmt::{self, Write};

use bas_runtime::{
    Controller, CycleCounter, DecideError, Decision, LoadError, Policy, SimCounter, UNLIMITED,
};
use cortex_m_rt::{entry, exception, ExceptionFrame};
use cortex_m_semihosting::hio;

/// One embedded blob and its states (generated from the manifest).
pub struct Entry {
    /// Name in the manifest.
    pub name: &'static str,
    /// The blob, in flash.
    pub blob: &'static [u8],
    /// State dimension.
    pub dim: usize,
    /// The states, row after row.
    pub states: &'static [f32],
}

include!(concat!(env!("OUT_DIR"), "/blobs.rs"));

/// Bytes of stack painted below the caller's frame before each decision.
const PAINT_BYTES: usize = 16 * 1024;
const PAINT: u32 = 0xA5C3_5A3C;

/// The DWT cycle counter (CYCCNT). QEMU does not model it and reads 0, which is why
/// the parity run uses an unlimited budget with it; on silicon it is the real clock.
pub struct DwtCounter;

impl DwtCounter {
    fn enable() -> Self {
        // SAFETY: single-threaded start-up; nothing else owns the core peripherals.
        let mut cp = unsafe { cortex_m::Peripherals::steal() };
        cp.DCB.enable_trace();
        cp.DWT.enable_cycle_counter();
        DwtCounter
    }
}

impl CycleCounter for DwtCounter {
    #[inline]
    fn now(&mut self) -> u32 {
        cortex_m::peripheral::DWT::cycle_count()
    }
}

/// The one counter type the firmware decides with: the DWT for the measured, unlimited
/// decisions, a `SimCounter` for the budgeted ones. One type means one copy of
/// `decide` in flash, as a real application would have.
pub enum Counter {
    /// The hardware cycle counter.
    Dwt(DwtCounter),
    /// The cost model's deterministic counter.
    Sim(SimCounter),
}

impl CycleCounter for Counter {
    #[inline]
    fn now(&mut self) -> u32 {
        match self {
            Counter::Dwt(c) => c.now(),
            Counter::Sim(c) => c.now(),
        }
    }

    #[inline]
    fn charge(&mut self, cycles: u32) {
        match self {
            Counter::Dwt(c) => c.charge(cycles),
            Counter::Sim(c) => c.charge(cycles),
        }
    }

    #[inline]
    fn is_model(&self) -> bool {
        matches!(self, Counter::Sim(_))
    }
}

static mut MARK: u32 = 0;

/// The marker the instruction-counting plugin watches (by this function's address).
#[no_mangle]
#[inline(never)]
pub extern "C" fn bas_mark(id: u32) {
    // SAFETY: single-threaded; a volatile store keeps the call from being optimised out.
    unsafe { core::ptr::write_volatile(core::ptr::addr_of_mut!(MARK), id) }
}

#[inline(never)]
fn run_decide(
    ctl: &mut Controller<'_>,
    state: &[f32],
    budget: u32,
    counter: &mut Counter,
) -> Result<Decision, DecideError> {
    ctl.decide(state, budget, counter)
}

/// One marked, unlimited decision; returns it with the stack it used, in bytes.
#[inline(never)]
fn measured(
    ctl: &mut Controller<'_>,
    state: &[f32],
    clock: &mut Counter,
    mark: u32,
) -> (Result<Decision, DecideError>, usize) {
    let sp = cortex_m::register::msp::read() as usize;
    let bottom = (sp - PAINT_BYTES) & !3;
    // Everything below the stack pointer is free (no interrupts are enabled).
    let mut p = bottom;
    while p < (sp & !3) {
        // SAFETY: inside the RAM region, below the live stack.
        unsafe { core::ptr::write_volatile(p as *mut u32, PAINT) };
        p += 4;
    }
    bas_mark(mark);
    let d = run_decide(ctl, state, UNLIMITED, clock);
    bas_mark(mark + 1);
    let mut p = bottom;
    // SAFETY: as above; reads only.
    while p < sp && unsafe { core::ptr::read_volatile(p as *const u32) } == PAINT {
        p += 4;
    }
    (d, sp - p)
}

/// A line buffer written with one semihosting call.
struct Line {
    buf: [u8; 256],
    len: usize,
}

impl Line {
    fn new() -> Self {
        Line {
            buf: [0; 256],
            len: 0,
        }
    }
}

impl Write for Line {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len + s.len();
        let dst = self.buf.get_mut(self.len..end).ok_or(fmt::Error)?;
        dst.copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

fn emit(args: fmt::Arguments<'_>) {
    let mut line = Line::new();
    let _ = line.write_fmt(args);
    let _ = line.write_str("\n");
    if let Ok(mut out) = hio::hstdout() {
        let _ = out.write_all(&line.buf[..line.len]);
    }
}

macro_rules! out {
    ($($t:tt)*) => { emit(format_args!($($t)*)) };
}

/// Exits QEMU with `code` through semihosting SYS_EXIT_EXTENDED (0x20).
fn exit(code: u32) -> ! {
    const SYS_EXIT_EXTENDED: usize = 0x20;
    const ADP_STOPPED_APPLICATION_EXIT: u32 = 0x20026;
    let block = [ADP_STOPPED_APPLICATION_EXIT, code];
    // SAFETY: a semihosting call with a valid parameter block.
    unsafe { cortex_m_semihosting::syscall(SYS_EXIT_EXTENDED, &block) };
    loop {
        cortex_m::asm::bkpt();
    }
}

fn print_decision(bi: usize, si: usize, mode: &str, d: &Decision) {
    let mut line = Line::new();
    let _ = write!(
        line,
        "R {bi} {si} {mode} {} {} {} {}",
        d.bits,
        d.queries,
        u8::from(d.truncated),
        d.action.len()
    );
    for a in &d.action {
        let _ = write!(line, " {:08x}", a.to_bits());
    }
    let _ = line.write_str("\n");
    if let Ok(mut out) = hio::hstdout() {
        let _ = out.write_all(&line.buf[..line.len]);
    }
}

#[cfg(not(feature = "no-decide"))]
fn run_entry(bi: usize, e: &Entry, clock: &mut Counter, mark: &mut u32) -> Result<u32, ()> {
    let policy = match Policy::new_checked(e.blob) {
        Ok(p) => p,
        // A kind compiled out of the runtime (firmware built without `all-kinds`).
        Err(LoadError::Unsupported) if !cfg!(feature = "all-kinds") => {
            out!("N {bi} {} skipped: kind not built in", e.name);
            return Ok(0);
        }
        Err(err) => {
            out!("E load {}: {err:?}", e.name);
            return Err(());
        }
    };
    if policy.state_dim() != e.dim {
        out!(
            "E {}: states have {} values, policy wants {}",
            e.name,
            e.dim,
            policy.state_dim()
        );
        return Err(());
    }
    out!("B {bi} {} {}", e.name, e.blob.len());
    let mut ctl = Controller::new(policy);
    let mut peak = 0;
    let mut n = 0;
    for (si, state) in e.states.chunks_exact(e.dim).enumerate() {
        let (d, stack) = measured(&mut ctl, state, clock, *mark);
        *mark += 2;
        let d = d.map_err(|err| out!("E decide {} state {si}: {err:?}", e.name))?;
        print_decision(bi, si, "u", &d);
        peak = peak.max(stack);
        let budget = ctl.budget_for(3);
        let d = run_decide(
            &mut ctl,
            state,
            budget,
            &mut Counter::Sim(SimCounter::new()),
        )
        .map_err(|err| out!("E decide {} state {si} (budget): {err:?}", e.name))?;
        print_decision(bi, si, "b3", &d);
        n += 2;
    }
    out!("S {bi} {peak}");
    Ok(n)
}

/// Without the runtime: the blobs and states are still embedded and read, so that the
/// difference in flash to the full build is the runtime's code.
#[cfg(feature = "no-decide")]
fn run_entry(bi: usize, e: &Entry, _clock: &mut Counter, _mark: &mut u32) -> Result<u32, ()> {
    let sum = e.blob.iter().fold(0u32, |s, &b| s.wrapping_add(b as u32));
    let st = e.states.iter().fold(0u32, |s, v| s ^ v.to_bits());
    out!("B {bi} {} {} {sum:08x} {st:08x}", e.name, e.blob.len());
    Ok(0)
}

#[entry]
fn main() -> ! {
    let mut clock = Counter::Dwt(DwtCounter::enable());
    out!("FW {}", ENTRIES.len());
    // Calibration pair: the instructions between two back-to-back marks.
    bas_mark(0);
    bas_mark(1);
    let mut mark = 2;
    let mut total = 0;
    for (bi, e) in ENTRIES.iter().enumerate() {
        match run_entry(bi, e, &mut clock, &mut mark) {
            Ok(n) => total += n,
            Err(()) => exit(1),
        }
    }
    let _ = clock.now();
    out!("DONE {total}");
    exit(0)
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    out!("E panic: {info}");
    exit(101)
}

#[exception]
unsafe fn HardFault(ef: &ExceptionFrame) -> ! {
    out!("E hard fault at pc {:#010x}", ef.pc());
    exit(3)
}
