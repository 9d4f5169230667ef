//! The sliding-mode term (33)–(36).
//!
//! With the master dynamics (32), the sliding variable (33) has
//! `σ̇ = M q̈_m / K_f − T̂_h + T̂_ve` (DESIGN §3.7), computed from the master observer's
//! estimates. `T_sliding = −K_l σ − K_s sw(σ)` (36), where `sw` is the paper's `sgn` when
//! the boundary layer `φ` is 0 and `sat(σ/φ)` otherwise (a named departure; its effect on
//! chattering is measured in `docs/controllers.md`).

use crate::{validate, Error, Result};

/// Gains of (36) and the boundary layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SmcSettings {
    /// Linear gain `K_l`, 1/s (`≥ 0`).
    pub k_l: f64,
    /// Switching gain `K_s`, N·m (`≥ 0`).
    pub k_s: f64,
    /// Boundary-layer width `φ`, N·m·s (`≥ 0`; 0 is the paper's `sgn`).
    pub phi: f64,
}

impl SmcSettings {
    /// Section IV.A: `K_l = K_s = 1.2`, `sgn`.
    pub const PAPER: SmcSettings = SmcSettings {
        k_l: 1.2,
        k_s: 1.2,
        phi: 0.0,
    };

    /// Check the settings; errors name `"{prefix}.k_l"` and so on.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        validate::nonnegative(&format!("{prefix}.k_l"), self.k_l)?;
        validate::nonnegative(&format!("{prefix}.k_s"), self.k_s)?;
        validate::nonnegative(&format!("{prefix}.phi"), self.phi)
    }
}

/// The sliding variable and the law (36).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlidingMode {
    settings: SmcSettings,
    sigma: f64,
}

impl SlidingMode {
    /// A sliding-mode term with `σ(0) = 0`.
    pub fn new(settings: SmcSettings, prefix: &str) -> Result<Self> {
        settings.validate(prefix)?;
        Ok(Self {
            settings,
            sigma: 0.0,
        })
    }

    /// Integrate `σ̇` over `dt` (forward Euler, (33)) and return `T_sliding` (36).
    pub fn step(&mut self, sigma_dot: f64, dt: f64) -> Result<f64> {
        if !sigma_dot.is_finite() {
            return Err(Error::numerical("sliding variable rate is not finite"));
        }
        self.sigma += dt * sigma_dot;
        Ok(self.torque())
    }

    /// `T_sliding` at the current `σ`.
    pub fn torque(&self) -> f64 {
        let s = self.sigma;
        let sw = if self.settings.phi > 0.0 {
            (s / self.settings.phi).clamp(-1.0, 1.0)
        } else if s > 0.0 {
            1.0
        } else if s < 0.0 {
            -1.0
        } else {
            0.0
        };
        -self.settings.k_l * s - self.settings.k_s * sw
    }

    /// Restart from `σ = 0` (on leaving the safe state: what `σ` integrated while the
    /// loop was open is not a tracking error).
    pub fn reset(&mut self) {
        self.sigma = 0.0;
    }

    /// The sliding variable `σ`, N·m·s.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// The settings.
    pub fn settings(&self) -> &SmcSettings {
        &self.settings
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn converges_against_a_constant_disturbance() {
        // σ̇ = T + d with T the law's output: σ reaches the boundary layer and T → −d.
        let d = 0.05;
        let mut s = SlidingMode::new(
            SmcSettings {
                k_l: 1.2,
                k_s: 1.2,
                phi: 0.01,
            },
            "smc",
        )
        .unwrap();
        let mut t = 0.0;
        for _ in 0..5000 {
            t = s.step(t + d, 1e-3).unwrap();
        }
        assert!((t + d).abs() < 1e-9, "T = {t}");
        assert!(s.sigma().abs() < 0.01);
    }

    #[test]
    fn sgn_chatters_with_amplitude_ks() {
        let mut s = SlidingMode::new(SmcSettings::PAPER, "smc").unwrap();
        let mut t = 0.0;
        let mut flips = 0;
        let mut last = 0.0_f64;
        for _ in 0..1000 {
            t = s.step(t + 0.05, 1e-3).unwrap();
            if t.signum() != last.signum() {
                flips += 1;
            }
            last = t;
        }
        // The paper's sgn switches (almost) every tick once on the surface.
        assert!(flips > 400, "flips {flips}");
        assert!(t.abs() > 1.0);
    }

    #[test]
    fn bad_settings_name_the_field() {
        let e = SlidingMode::new(
            SmcSettings {
                k_l: -1.0,
                k_s: 1.0,
                phi: 0.0,
            },
            "smc",
        )
        .unwrap_err();
        assert!(matches!(e, Error::Config { ref field, .. } if field == "smc.k_l"));
    }
}
