//! Which kernels a network runs: the instruction set of the direct convolution and the vector
//! activations, and whether the 3x3 layers with padding 1 use Winograd. It is a setting of each
//! network, chosen when it is built ([`crate::nets::e2p::E2p::with_kernels`]); the default is the best
//! this CPU has. Nothing in the library reads the environment: a program that wants a switch (the
//! benches' `POLFUSE_KERNEL`, the CLI's `--isa`) parses it and passes the choice.
//!
//! Every choice computes the same network; results differ by rounding only (the parity tests hold
//! with each, `tests/parity_e2p.rs` runs them all).

use crate::error::{Error, Result};

/// An instruction set the engine has kernels for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Isa {
    /// AVX-512F: 16-lane direct and Winograd kernels.
    Avx512,
    /// AVX2 + FMA: 8-lane kernels (two halves per 16-pixel vector).
    Avx2,
    /// No vector kernel: im2col + `gemm` for every convolution, scalar activations (libm). The only
    /// choice off x86-64.
    Portable,
}

impl Isa {
    /// Every instruction set, best first.
    pub const ALL: [Isa; 3] = [Isa::Avx512, Isa::Avx2, Isa::Portable];

    /// Its name: `avx512`, `avx2` or `portable`.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Portable => "portable",
        }
    }

    /// True when this CPU can run it.
    pub fn is_available(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma"),
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Avx512 | Isa::Avx2 => false,
            Isa::Portable => true,
        }
    }

    /// The best this CPU can run.
    pub fn detect() -> Isa {
        static BEST: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *BEST.get_or_init(|| Isa::ALL.into_iter().find(|i| i.is_available()).unwrap_or(Isa::Portable))
    }

    /// The ones this CPU can run, best first.
    pub fn available() -> impl Iterator<Item = Isa> {
        Isa::ALL.into_iter().filter(|i| i.is_available())
    }
}

impl std::fmt::Display for Isa {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Isa {
    type Err = Error;

    /// `avx512`, `avx2` or `portable`.
    fn from_str(s: &str) -> Result<Isa> {
        Isa::ALL.into_iter().find(|i| i.name() == s).ok_or_else(|| {
            Error::Input(format!(
                "unknown instruction set '{s}': expected avx512, avx2 or portable"
            ))
        })
    }
}

/// A network's kernel choice: an instruction set this CPU has, and Winograd on or off (it runs only
/// with a vector instruction set).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Kernels {
    isa: Isa,
    winograd: bool,
}

impl Kernels {
    /// The best this CPU has, with Winograd where it runs.
    pub fn best() -> Kernels {
        Kernels {
            isa: Isa::detect(),
            winograd: Isa::detect() != Isa::Portable,
        }
    }

    /// `isa` with Winograd on or off; an instruction set this CPU lacks is refused.
    pub fn new(isa: Isa, winograd: bool) -> Result<Kernels> {
        if !isa.is_available() {
            return Err(Error::Input(format!("this CPU cannot run the {isa} kernels")));
        }
        Ok(Kernels {
            isa,
            winograd: winograd && isa != Isa::Portable,
        })
    }

    /// Every choice this CPU can run: each instruction set with Winograd, and without where it can
    /// run at all. For tests and benches that compare the paths.
    pub fn every() -> Vec<Kernels> {
        Isa::available()
            .flat_map(|isa| {
                let with = Kernels { isa, winograd: true };
                let without = Kernels { isa, winograd: false };
                if isa == Isa::Portable {
                    vec![without]
                } else {
                    vec![with, without]
                }
            })
            .collect()
    }

    /// The instruction set.
    pub fn isa(self) -> Isa {
        self.isa
    }

    /// True when the 3x3 layers with padding 1 run Winograd.
    pub fn winograd(self) -> bool {
        self.winograd
    }
}

impl Default for Kernels {
    fn default() -> Self {
        Kernels::best()
    }
}

impl std::fmt::Display for Kernels {
    /// `avx512`, `avx512 without Winograd`, `avx2`, ..., `portable`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.isa != Isa::Portable && !self.winograd {
            write!(f, "{} without Winograd", self.isa)
        } else {
            write!(f, "{}", self.isa)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_ones_are_refused() {
        for isa in Isa::ALL {
            assert_eq!(isa.name().parse::<Isa>().unwrap(), isa);
        }
        let e = "sse9".parse::<Isa>().unwrap_err().to_string();
        assert!(e.contains("sse9") && e.contains("avx2"), "{e}");
    }

    #[test]
    fn the_portable_path_is_always_there_and_never_runs_winograd() {
        let k = Kernels::new(Isa::Portable, true).unwrap();
        assert!(!k.winograd());
        assert!(Kernels::every().contains(&k));
        assert_eq!(Kernels::best().isa(), Isa::detect());
        assert!(Isa::detect().is_available());
    }

    #[test]
    fn an_instruction_set_the_cpu_lacks_is_refused() {
        for isa in Isa::ALL.into_iter().filter(|i| !i.is_available()) {
            let e = Kernels::new(isa, true).unwrap_err().to_string();
            assert!(e.contains(isa.name()), "{e}");
        }
        assert_eq!(
            Kernels::every().len(),
            Isa::available()
                .map(|i| if i == Isa::Portable { 1 } else { 2 })
                .sum::<usize>()
        );
    }
}
