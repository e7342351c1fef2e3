//! The part a policy is deployed to: flash for the blob, and a cycle budget per decision
//! from the part's clock and the control period. `[deploy]` in a spec names them; a spec
//! without it gets [`DEFAULT_BLOB_BYTES`] and [`DEFAULT_CYCLES`] (an STM32F407 deciding
//! every millisecond), so that no default writes a blob that no listed part holds.
//!
//! Adding a part: one entry in [`PARTS`] (its name as a spec spells it, flash, RAM, clock),
//! a line in the README's "Fitting the part" table. The cost model is the Cortex-M4F's
//! (`bas_runtime::CostModel`), so only Cortex-M4F parts are listed.

use bas_runtime::{Controller, CostModel, Policy};

/// A microcontroller a policy can be flashed to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Part {
    /// Its name in a spec (`[deploy] part = "..."`).
    pub name: &'static str,
    /// Flash, in bytes.
    pub flash_bytes: usize,
    /// RAM, in bytes.
    pub ram_bytes: usize,
    /// Core clock, in Hz.
    pub clock_hz: u64,
}

/// The parts `[deploy] part` may name (all Cortex-M4F, the core the cost model counts).
pub const PARTS: &[Part] = &[
    Part {
        name: "stm32f407",
        flash_bytes: 1 << 20,
        ram_bytes: 192 << 10,
        clock_hz: 168_000_000,
    },
    Part {
        name: "nrf52840",
        flash_bytes: 1 << 20,
        ram_bytes: 256 << 10,
        clock_hz: 64_000_000,
    },
    Part {
        name: "stm32l432",
        flash_bytes: 256 << 10,
        ram_bytes: 64 << 10,
        clock_hz: 80_000_000,
    },
    Part {
        name: "stm32g431",
        flash_bytes: 128 << 10,
        ram_bytes: 32 << 10,
        clock_hz: 170_000_000,
    },
];

/// Flash left to the firmware beside the blob when a part is named without
/// `max_blob_bytes`: the blob may take the rest.
pub const FIRMWARE_FLASH_BYTES: usize = 64 << 10;

/// The blob budget of a spec without `[deploy]`: 256 KiB.
pub const DEFAULT_BLOB_BYTES: usize = 256 << 10;

/// The clock of a spec that names neither a part nor `clock_hz` (an STM32F407's).
pub const DEFAULT_CLOCK_HZ: u64 = 168_000_000;

/// The decision period of a spec without `period` (1 ms), in seconds.
pub const DEFAULT_PERIOD_S: f64 = 0.001;

/// The cycle budget of a spec without `[deploy]`: 1 ms at 168 MHz.
pub const DEFAULT_CYCLES: u64 = 168_000;

/// The part named `name`, if listed.
pub fn part(name: &str) -> Option<&'static Part> {
    PARTS.iter().find(|p| p.name.eq_ignore_ascii_case(name))
}

/// What a policy needs of a Cortex-M4F, from the runtime's own bounds and cost model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Footprint {
    /// Flash for the blob.
    pub blob_bytes: usize,
    /// RAM the `Controller` takes.
    pub controller_ram_bytes: usize,
    /// Most stack `decide` takes.
    pub stack_bytes: usize,
    /// Queries of a complete decision.
    pub queries: u32,
    /// Instructions of a complete decision, worst case (cost model).
    pub instructions: u32,
    /// Cycles of a complete decision, worst case (cost model, 2 cycles an instruction).
    pub cycles: u32,
}

impl Footprint {
    /// The footprint of `policy`, whose blob is `blob_bytes` long.
    pub fn of(policy: &Policy<'_>, blob_bytes: usize) -> Footprint {
        let instructions =
            Controller::with_cost_model(policy.clone(), CostModel::CORTEX_M4F_INSTRUCTIONS);
        let cycles = Controller::new(policy.clone());
        Footprint {
            blob_bytes,
            controller_ram_bytes: bas_runtime::CONTROLLER_BYTES_32,
            stack_bytes: bas_runtime::DECIDE_STACK_BOUND_M4F,
            queries: cycles.full_queries(),
            instructions: instructions.full_budget(),
            cycles: cycles.full_budget(),
        }
    }

    /// Whether the blob fits `part`'s flash beside [`FIRMWARE_FLASH_BYTES`] of firmware.
    pub fn fits_flash(&self, part: &Part) -> bool {
        self.blob_bytes + FIRMWARE_FLASH_BYTES <= part.flash_bytes
    }

    /// Whether the controller and `decide`'s stack fit `part`'s RAM.
    pub fn fits_ram(&self, part: &Part) -> bool {
        self.controller_ram_bytes + self.stack_bytes <= part.ram_bytes
    }

    /// Seconds a complete decision takes on `part`'s clock (cost model).
    pub fn decision_seconds(&self, part: &Part) -> f64 {
        f64::from(self.cycles) / part.clock_hz as f64
    }

    /// Whether the policy fits `part`'s flash and RAM and a complete decision fits a
    /// control period of `period_s`.
    pub fn fits(&self, part: &Part, period_s: f64) -> bool {
        self.fits_flash(part)
            && self.fits_ram(part)
            && f64::from(self.cycles) <= part.clock_hz as f64 * period_s
    }

    /// The listed parts this fits at `period_s`.
    pub fn parts(&self, period_s: f64) -> Vec<&'static Part> {
        PARTS.iter().filter(|p| self.fits(p, period_s)).collect()
    }
}

#[cfg(test)]
mod test {
    use super::*;

    #[test]
    fn the_default_is_an_stm32f407_deciding_every_millisecond() {
        let f407 = part("STM32F407").unwrap();
        assert_eq!(
            (f407.clock_hz as f64 * DEFAULT_PERIOD_S).round() as u64,
            DEFAULT_CYCLES
        );
        assert_eq!(f407.clock_hz, DEFAULT_CLOCK_HZ);
        assert!(part("nosuch").is_none());
        // A footprint at the default's limits fits the default part, one byte or cycle
        // more does not.
        let at = Footprint {
            blob_bytes: DEFAULT_BLOB_BYTES,
            controller_ram_bytes: 1072,
            stack_bytes: 1280,
            queries: 8,
            instructions: (DEFAULT_CYCLES / 2) as u32,
            cycles: DEFAULT_CYCLES as u32,
        };
        assert!(at.fits(f407, DEFAULT_PERIOD_S));
        assert!(!Footprint {
            cycles: at.cycles + 1,
            ..at
        }
        .fits(f407, DEFAULT_PERIOD_S));
        assert!(at.parts(DEFAULT_PERIOD_S).contains(&f407));
    }
}
