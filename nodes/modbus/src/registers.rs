//! The register map of the Modbus output (docs/OUTPUTS.md): what a measurement puts in the
//! input registers, float32 in two registers, high word first.

use plumb_shm_types::{measurement_flags, measurement_status, PileMeasurement};

/// Registers 0–18.
pub const COUNT: usize = 19;
/// Register 12 before the first measurement, and when none has come for a while.
pub const NO_MEASUREMENT: u16 = 0xFFFF;
/// Register 14: counts up once a second, whatever the measurements do.
pub const HEARTBEAT: usize = 14;

/// The registers of one measurement (the heartbeat's slot left as it is):
///
/// | address | value |
/// | --- | --- |
/// | 0–1 | verticality_deg (float32) |
/// | 2–3 | inclination_deg |
/// | 4–5 | azimuth_deg |
/// | 6–7 | roll_deg |
/// | 8–9 | pitch_deg |
/// | 10–11 | sigma_deg |
/// | 12 | status (docs/STATUS.md; 0 = ok, 0xFFFF none) |
/// | 13 | seq, low 16 bits |
/// | 14 | heartbeat |
/// | 15 | tolerance band: 0 none, 1 within, 2 near, 3 outside |
/// | 16 | alarm: 1 raised |
/// | 17 | azimuth reference: 0 global, 1 hull (no heading) |
/// | 18 | the camera at fault (index in the rig), 0xFFFF none |
///
/// Angles are NaN when the measurement is not ok.
pub fn write(regs: &mut [u16; COUNT], m: &PileMeasurement) {
    let ok = m.status == measurement_status::OK;
    let angles = [m.verticality_deg, m.inclination_deg, m.azimuth_deg, m.roll_deg, m.pitch_deg, m.sigma_deg];
    for (i, v) in angles.into_iter().enumerate() {
        let v = if ok { v as f32 } else { f32::NAN };
        let [hi, lo] = float_words(v);
        regs[2 * i] = hi;
        regs[2 * i + 1] = lo;
    }
    regs[12] = m.status as u16;
    regs[13] = (m.seq & 0xFFFF) as u16;
    regs[15] = m.tolerance as u16;
    regs[16] = u16::from(m.flags & measurement_flags::ALARM != 0);
    regs[17] = u16::from(m.flags & measurement_flags::NO_HEADING != 0);
    regs[18] = if measurement_status::per_camera(m.status) { m.status_camera as u16 } else { 0xFFFF };
}

/// The registers when there is no measurement to give: NaN angles, status 0xFFFF.
pub fn clear(regs: &mut [u16; COUNT]) {
    for i in 0..6 {
        let [hi, lo] = float_words(f32::NAN);
        regs[2 * i] = hi;
        regs[2 * i + 1] = lo;
    }
    regs[12] = NO_MEASUREMENT;
    regs[15] = 0;
    regs[17] = 0;
    regs[18] = 0xFFFF;
}

/// A float32 as two registers, high word first (big-endian, "ABCD").
pub fn float_words(v: f32) -> [u16; 2] {
    let bits = v.to_bits();
    [(bits >> 16) as u16, (bits & 0xFFFF) as u16]
}

/// The float32 of two registers, high word first.
pub fn float_of(words: [u16; 2]) -> f32 {
    f32::from_bits((u32::from(words[0]) << 16) | u32::from(words[1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn floats_go_high_word_first() {
        // 1.0f32 is 0x3F80_0000.
        assert_eq!(float_words(1.0), [0x3F80, 0x0000]);
        assert_eq!(float_of(float_words(89.987_65)), 89.987_65);
    }

    #[test]
    fn a_measurement_fills_the_map_and_not_ok_gives_nan() {
        let mut regs = [0u16; COUNT];
        regs[HEARTBEAT] = 7;
        let m = PileMeasurement {
            seq: 70_001,
            verticality_deg: 89.9,
            inclination_deg: 0.1,
            azimuth_deg: 45.0,
            roll_deg: 89.93,
            pitch_deg: 89.93,
            sigma_deg: 0.002,
            tolerance: plumb_shm_types::tolerance_band::WITHIN,
            ..PileMeasurement::default()
        };
        write(&mut regs, &m);
        assert_eq!(float_of([regs[2], regs[3]]), 0.1);
        assert_eq!(regs[12], 0);
        assert_eq!(regs[13], (70_001 % 65_536) as u16);
        assert_eq!((regs[HEARTBEAT], regs[15], regs[16], regs[18]), (7, 1, 0, 0xFFFF));
        let lost = PileMeasurement { status: measurement_status::POOR_FIT, status_camera: 1, ..m };
        write(&mut regs, &lost);
        assert!(float_of([regs[0], regs[1]]).is_nan());
        assert_eq!((regs[12], regs[18]), (7, 1));
        clear(&mut regs);
        assert_eq!(regs[12], NO_MEASUREMENT);
    }
}
