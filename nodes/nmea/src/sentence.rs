//! The sentences of the NMEA output (docs/OUTPUTS.md): `$--XDR` with the pile's tilt about both
//! axes and its inclination, and `$PPLMV`, plumb's proprietary verticality sentence. Pure
//! formatting, so that a test can hold every field to its definition.

use plumb_shm_types::{measurement_flags, measurement_status, tolerance_band, PileMeasurement};

/// The checksum of a sentence: XOR of every character between `$` and `*`.
pub fn checksum(body: &str) -> u8 {
    body.bytes().fold(0, |a, b| a ^ b)
}

/// `$<body>*hh<CR><LF>`.
pub fn sentence(body: &str) -> String {
    format!("${body}*{:02X}\r\n", checksum(body))
}

/// The tilt from vertical within one vertical plane, signed towards the axis's + side, degrees,
/// from that plane's angle (`roll_deg` or `pitch_deg`, INTERFACES.md §1, in (−90, 90]):
/// `90 − angle` for a positive angle (the pile's top on the + side), `−90 − angle` for a
/// negative one. It is `atan(x / z)` (or `atan(y / z)`) of the global axis: 0 when vertical,
/// and never the 180°-odd figure that `90 − angle` alone gives a pile leaning to the − side.
pub fn tilt_deg(angle_deg: f64) -> f64 {
    if angle_deg >= 0.0 {
        90.0 - angle_deg
    } else {
        -90.0 - angle_deg
    }
}

fn ok(m: &PileMeasurement) -> bool {
    m.status == measurement_status::OK
}

/// A field of `decimals` decimals, empty when the measurement has no angles.
fn field(m: &PileMeasurement, v: f64, decimals: usize) -> String {
    if ok(m) && v.is_finite() {
        format!("{v:.decimals$}")
    } else {
        String::new()
    }
}

/// `$<talker>XDR,A,<tilt x>,D,PILE_X,A,<tilt y>,D,PILE_Y,A,<inclination>,D,PILE_INCL*hh`: three
/// angle transducers (type `A`, unit `D`egrees), 3 decimals; empty values when not ok.
pub fn xdr(talker: &str, m: &PileMeasurement) -> String {
    let x = field(m, tilt_deg(m.roll_deg), 3);
    let y = field(m, tilt_deg(m.pitch_deg), 3);
    let incl = field(m, m.inclination_deg, 3);
    sentence(&format!("{talker}XDR,A,{x},D,PILE_X,A,{y},D,PILE_Y,A,{incl},D,PILE_INCL"))
}

/// UTC time of day of a run-clock instant (UNIX epoch ns), `hhmmss.ss`.
pub fn utc_hhmmss(t_ns: i64) -> String {
    let centis = t_ns.div_euclid(10_000_000);
    let (day_centis, cs) = (centis.rem_euclid(8_640_000), centis.rem_euclid(100));
    let s = day_centis / 100;
    format!("{:02}{:02}{:02}.{cs:02}", s / 3600, s / 60 % 60, s % 60)
}

/// `$PPLMV,<time>,<verticality>,<inclination>,<azimuth>,<T|R>,<σ>,<status>,<camera>,<band>,<alarm>*hh`:
/// - time: the exposure's UTC time of day, `hhmmss.ss`;
/// - verticality, inclination and σ with 4 decimals, azimuth with 2, degrees; empty when not ok;
/// - `T` when the azimuth is global (true north), `R` when it is relative to the hull (no heading);
/// - status: its number (docs/STATUS.md; 0 = ok), and the index of the camera at fault, if any;
/// - band: `W`ithin, `N`ear, `O`utside, empty when not ok; alarm `1` raised, `0` not.
pub fn plmv(m: &PileMeasurement) -> String {
    let reference = match (ok(m), m.flags & measurement_flags::NO_HEADING != 0) {
        (false, _) => "",
        (true, false) => "T",
        (true, true) => "R",
    };
    let camera = if measurement_status::per_camera(m.status) { m.status_camera.to_string() } else { String::new() };
    let band = match m.tolerance {
        tolerance_band::WITHIN => "W",
        tolerance_band::NEAR => "N",
        tolerance_band::OUTSIDE => "O",
        _ => "",
    };
    let alarm = u8::from(m.flags & measurement_flags::ALARM != 0);
    sentence(&format!(
        "PPLMV,{},{},{},{},{reference},{},{},{camera},{band},{alarm}",
        utc_hhmmss(m.t_ns),
        field(m, m.verticality_deg, 4),
        field(m, m.inclination_deg, 4),
        field(m, m.azimuth_deg, 2),
        field(m, m.sigma_deg, 4),
        m.status,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measurement() -> PileMeasurement {
        PileMeasurement {
            t_ns: 1_765_000_000_123_456_789 + 3_600_000_000_000,
            verticality_deg: 89.9,
            inclination_deg: 0.1,
            roll_deg: 89.95,
            pitch_deg: -89.92,
            azimuth_deg: 301.234,
            sigma_deg: 0.00123,
            tolerance: tolerance_band::WITHIN,
            ..PileMeasurement::default()
        }
    }

    #[test]
    fn the_checksum_is_the_xor_between_dollar_and_star() {
        assert_eq!(checksum("YXXDR,A,000.034,D,N,A,-00.625,D,E"), 0x5F);
        // The textbook GLL example, whose published checksum is 31.
        let s = sentence("GPGLL,4916.45,N,12311.12,W,225444,A");
        assert_eq!(s, "$GPGLL,4916.45,N,12311.12,W,225444,A*31\r\n");
    }

    #[test]
    fn xdr_carries_signed_tilts_and_the_inclination() {
        let s = xdr("YX", &measurement());
        assert!(s.starts_with("$YXXDR,A,0.050,D,PILE_X,A,-0.080,D,PILE_Y,A,0.100,D,PILE_INCL*"), "{s}");
        assert!(s.ends_with("\r\n") && s.len() <= 82, "{s}");
        assert_eq!(tilt_deg(90.0), 0.0);
        assert!((tilt_deg(-89.9) + 0.1).abs() < 1e-9);
    }

    #[test]
    fn a_measurement_that_is_not_ok_sends_empty_fields() {
        let m = PileMeasurement {
            status: measurement_status::CAMERA_LOST,
            status_camera: 1,
            tolerance: tolerance_band::NONE,
            flags: measurement_flags::ALARM,
            ..measurement()
        };
        assert!(xdr("II", &m).starts_with("$IIXDR,A,,D,PILE_X,A,,D,PILE_Y,A,,D,PILE_INCL*"));
        let p = plmv(&m);
        let body = &p[1..p.len() - 5];
        assert_eq!(body.split(',').skip(2).collect::<Vec<_>>(), ["", "", "", "", "", "4", "1", "", "1"], "{p}");
    }

    #[test]
    fn plmv_carries_time_angles_sigma_and_status() {
        let p = plmv(&measurement());
        let body = &p[1..p.len() - 5];
        let hh = u8::from_str_radix(&p[p.len() - 4..p.len() - 2], 16).unwrap();
        assert_eq!(hh, checksum(body));
        let fields: Vec<_> = body.split(',').collect();
        // 1_765_000_000 s is 2025-12-06 05:46:40 UTC; one hour later, plus 0.12 s.
        assert_eq!(fields, ["PPLMV", "064640.12", "89.9000", "0.1000", "301.23", "T", "0.0012", "0", "", "W", "0"]);
        assert!(p.len() <= 82);
        assert_eq!(utc_hhmmss(-1), "235959.99");
    }
}
