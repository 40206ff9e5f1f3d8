//! The installation tolerance and its alarm: whether the pile's inclination is within, near or
//! outside the tolerance, with hysteresis, so that a reading hovering at a threshold (noise of a
//! few thousandths of a degree) does not make the band, or the crew's horn, chatter.

use serde::{Deserialize, Serialize};

/// `[tolerance]` of a pipeline: the thresholds on inclination, degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Tolerance {
    /// The installation tolerance: beyond it, the pile is outside and the alarm is raised.
    pub inclination_deg: f64,
    /// The warning threshold: beyond it (and within the tolerance), the pile is near.
    pub near_deg: f64,
    /// How far below a threshold the inclination must come back before its band falls.
    pub hysteresis_deg: f64,
}

impl Default for Tolerance {
    fn default() -> Self {
        Self { inclination_deg: 0.25, near_deg: 0.2, hysteresis_deg: 0.01 }
    }
}

impl Tolerance {
    /// `0 < near_deg ≤ inclination_deg`, and a hysteresis smaller than the near band.
    pub fn check(&self) -> Result<(), String> {
        let Self { inclination_deg: tol, near_deg: near, hysteresis_deg: h } = *self;
        if !(tol.is_finite() && near.is_finite() && h.is_finite()) {
            return Err("tolerance: inclination_deg, near_deg and hysteresis_deg must be numbers".into());
        }
        if !(0.0 < near && near <= tol) {
            return Err(format!(
                "tolerance: need 0 < near_deg ≤ inclination_deg, got near_deg {near}, inclination_deg {tol}"
            ));
        }
        if !(0.0..near).contains(&h) {
            return Err(format!("tolerance: hysteresis_deg must be ≥ 0 and below near_deg ({near}), got {h}"));
        }
        Ok(())
    }

    /// The band of an inclination, with the thresholds lowered by `lower_deg`.
    fn band(&self, inclination_deg: f64, lower_deg: f64) -> Band {
        if inclination_deg > self.inclination_deg - lower_deg {
            Band::Outside
        } else if inclination_deg > self.near_deg - lower_deg {
            Band::Near
        } else {
            Band::Within
        }
    }
}

/// Where an inclination lies against the tolerance. Ordered: within < near < outside.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Band {
    Within,
    Near,
    Outside,
}

impl Band {
    pub fn name(self) -> &'static str {
        match self {
            Band::Within => "within",
            Band::Near => "near",
            Band::Outside => "outside",
        }
    }
}

/// The band over a stream of measurements. A band rises as soon as its threshold is passed
/// and falls only when the inclination is `hysteresis_deg` below it. A measurement without
/// angles (not ok) leaves the band as it was: the alarm is not cleared by a lost camera, only
/// by a measurement back within.
#[derive(Debug, Clone)]
pub struct Alarm {
    tolerance: Tolerance,
    band: Option<Band>,
}

impl Alarm {
    pub fn new(tolerance: Tolerance) -> Self {
        Self { tolerance, band: None }
    }

    /// Takes the next measurement's inclination (`None` when it has no angles) and returns the
    /// band it is in (`None` when it has none).
    pub fn update(&mut self, inclination_deg: Option<f64>) -> Option<Band> {
        let x = inclination_deg.filter(|x| x.is_finite())?;
        let rise = self.tolerance.band(x, 0.0);
        let fall = self.tolerance.band(x, self.tolerance.hysteresis_deg);
        let band = match self.band {
            Some(b) if rise > b => rise,
            Some(b) if fall < b => fall,
            Some(b) => b,
            None => rise,
        };
        self.band = Some(band);
        Some(band)
    }

    /// Whether the alarm is raised: the last measured band was outside.
    pub fn raised(&self) -> bool {
        self.band == Some(Band::Outside)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_band_rises_at_once_and_falls_past_the_hysteresis() {
        let mut a = Alarm::new(Tolerance::default());
        let bands: Vec<_> =
            [0.1, 0.21, 0.195, 0.189, 0.251, 0.245, 0.242, 0.239, 0.1].into_iter().map(|x| a.update(Some(x))).collect();
        use Band::*;
        assert_eq!(bands, [Within, Near, Near, Within, Outside, Outside, Outside, Near, Within].map(Some).to_vec());
    }

    #[test]
    fn noise_at_a_threshold_raises_the_alarm_once() {
        let mut a = Alarm::new(Tolerance::default());
        let mut changes = 0;
        let mut raised = false;
        for i in 0..1000 {
            // 0.25° ± 0.004°, crossing the tolerance every few samples.
            let x = 0.25 + 0.004 * ((i as f64) * 2.399).sin();
            a.update(Some(x));
            if a.raised() != raised {
                raised = a.raised();
                changes += 1;
            }
        }
        assert_eq!(changes, 1, "raised once, never cleared within the hysteresis");
    }

    #[test]
    fn a_measurement_without_angles_keeps_the_alarm() {
        let mut a = Alarm::new(Tolerance::default());
        assert_eq!(a.update(Some(0.3)), Some(Band::Outside));
        assert!(a.raised());
        assert_eq!(a.update(None), None);
        assert_eq!(a.update(Some(f64::NAN)), None);
        assert!(a.raised());
        assert_eq!(a.update(Some(0.05)), Some(Band::Within));
        assert!(!a.raised());
    }

    #[test]
    fn thresholds_that_make_no_sense_are_refused() {
        assert!(Tolerance::default().check().is_ok());
        let bad = [
            Tolerance { near_deg: 0.3, ..Tolerance::default() },
            Tolerance { near_deg: 0.0, ..Tolerance::default() },
            Tolerance { hysteresis_deg: 0.2, ..Tolerance::default() },
            Tolerance { hysteresis_deg: -0.01, ..Tolerance::default() },
            Tolerance { inclination_deg: f64::NAN, ..Tolerance::default() },
        ];
        for t in bad {
            assert!(t.check().is_err(), "{t:?}");
        }
    }
}
