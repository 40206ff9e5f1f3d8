//! The pure part of fusion: pairing observations by exposure time, attitude interpolation on
//! rotations, and the measurement with its propagated uncertainty. No iceoryx2 here, so it is
//! tested directly.

use nalgebra::{Rotation3, UnitQuaternion};
use plumb_model::angles::upward;
use plumb_model::camera::CameraModel;
use plumb_model::plane::{axis_from_planes_weighted, plane_intersection_sine, point_on_axis, ImageLine};
use plumb_model::{Mat3, PileAngles, Vec3};
use plumb_shm_types::{
    attitude_flags, axis_status, fixed_text, measurement_flags, measurement_status, text_of, AttitudeSample,
    AxisObservation, CameraQuality, PileMeasurement, Trace, MAX_CAMERAS,
};
use std::collections::VecDeque;

/// The observations of one exposure, one slot per camera.
#[derive(Debug, Clone)]
pub struct Pair {
    pub exposure_ns: i64,
    pub obs: Vec<Option<AxisObservation>>,
    /// When the first observation of the pair arrived, monotonic ns.
    pub arrived_mono_ns: i64,
}

impl Pair {
    fn complete(&self) -> bool {
        self.obs.iter().all(Option::is_some)
    }
}

/// Live start-up: the cameras come up one after the other (a first render, a device to open,
/// a stream to connect), so the first pairs may lack a camera that had not begun streaming at
/// their exposure. Such pairs are held back rather than reported `camera_lost`, for at most
/// `grace_ns` after the first observation. A pair that lacks a camera which was streaming by
/// then is `camera_lost`, as always, and so is every pair after the grace: a camera that never
/// came up is reported once the grace is over.
#[derive(Debug)]
pub struct StartUp {
    /// Per camera, the exposure of its first observation.
    first_exposure_ns: Vec<Option<i64>>,
    first_mono_ns: Option<i64>,
    grace_ns: i64,
    /// Pairs held back so far.
    pub held_back: u64,
}

impl StartUp {
    /// For `cameras` cameras; a grace of 0 holds nothing back (replays).
    pub fn new(cameras: usize, grace_ns: i64) -> Self {
        Self { first_exposure_ns: vec![None; cameras], first_mono_ns: None, grace_ns, held_back: 0 }
    }

    /// Camera `camera` sent an observation of the exposure `exposure_ns`, at `now_mono_ns`.
    pub fn saw(&mut self, camera: usize, exposure_ns: i64, now_mono_ns: i64) {
        if let Some(first) = self.first_exposure_ns.get_mut(camera) {
            first.get_or_insert(exposure_ns);
        }
        self.first_mono_ns.get_or_insert(now_mono_ns);
    }

    /// The cameras not heard from yet.
    pub fn unheard(&self) -> impl Iterator<Item = usize> + '_ {
        self.first_exposure_ns.iter().enumerate().filter(|(_, f)| f.is_none()).map(|(i, _)| i)
    }

    /// Whether the grace is still running.
    pub fn in_grace(&self, now_mono_ns: i64) -> bool {
        self.first_mono_ns.is_none_or(|t| now_mono_ns - t < self.grace_ns)
    }

    /// Whether `pair` is held back (and counted): during the grace, it lacks a camera that had
    /// not begun streaming at its exposure.
    pub fn holds_back(&mut self, pair: &Pair, now_mono_ns: i64) -> bool {
        let before_start = |(o, first): (&Option<AxisObservation>, &Option<i64>)| {
            o.is_none() && first.is_none_or(|t| pair.exposure_ns < t)
        };
        let held = self.grace_ns > 0
            && self.in_grace(now_mono_ns)
            && pair.obs.iter().zip(&self.first_exposure_ns).any(before_start);
        self.held_back += u64::from(held);
        held
    }
}

/// Pairs observations of the cameras whose exposures lie within a tolerance.
#[derive(Debug)]
pub struct Pairing {
    cameras: usize,
    tolerance_ns: i64,
    /// An incomplete pair is given up (one camera is lost) once the other cameras have moved on
    /// by this much exposure time, or it has waited this long.
    give_up_ns: i64,
    pending: Vec<Pair>,
    newest_exposure_ns: i64,
    /// Per camera, the newest exposure it delivered: frames arrive in order per camera, so a
    /// camera that delivered a later one will not fill an older pair.
    newest_per_camera: Vec<i64>,
    /// Exposure of the last pair that became a measurement: an observation older than this
    /// arrived too late and is dropped (its pair was already given up).
    done_up_to_ns: i64,
    /// Observations dropped as late.
    pub late: u64,
}

impl Pairing {
    pub fn new(cameras: usize, tolerance_ns: i64, give_up_ns: i64) -> Self {
        Self {
            cameras,
            tolerance_ns,
            give_up_ns,
            pending: Vec::new(),
            newest_exposure_ns: i64::MIN,
            newest_per_camera: vec![i64::MIN; cameras],
            done_up_to_ns: i64::MIN,
            late: 0,
        }
    }

    pub fn add(&mut self, obs: AxisObservation, now_mono_ns: i64) {
        let cam = obs.camera as usize;
        if cam >= self.cameras {
            return;
        }
        if obs.exposure_ns <= self.done_up_to_ns.saturating_add(self.tolerance_ns) && self.done_up_to_ns != i64::MIN {
            self.late += 1;
            return;
        }
        self.newest_exposure_ns = self.newest_exposure_ns.max(obs.exposure_ns);
        self.newest_per_camera[cam] = self.newest_per_camera[cam].max(obs.exposure_ns);
        let tol = self.tolerance_ns;
        if let Some(p) =
            self.pending.iter_mut().find(|p| p.obs[cam].is_none() && (p.exposure_ns - obs.exposure_ns).abs() <= tol)
        {
            p.obs[cam] = Some(obs);
            return;
        }
        let mut slots = vec![None; self.cameras];
        slots[cam] = Some(obs);
        self.pending.push(Pair { exposure_ns: obs.exposure_ns, obs: slots, arrived_mono_ns: now_mono_ns });
        self.pending.sort_by_key(|p| p.exposure_ns);
    }

    /// Takes the pairs that are complete, or incomplete for good, in exposure order: a pair is
    /// not released while an older one may still be completed, so measurements leave in time
    /// order. An incomplete pair is given up when each missing camera has delivered a later
    /// frame, or when the others moved on by `give_up_ns`, or after waiting `give_up_ns`.
    pub fn ready(&mut self, now_mono_ns: i64) -> Vec<Pair> {
        let mut out = Vec::new();
        while let Some(p) = self.pending.first() {
            let missing_moved_on = p
                .obs
                .iter()
                .zip(&self.newest_per_camera)
                .all(|(o, newest)| o.is_some() || *newest > p.exposure_ns + self.tolerance_ns);
            let timed_out = self.newest_exposure_ns.saturating_sub(p.exposure_ns) > self.give_up_ns
                || now_mono_ns.saturating_sub(p.arrived_mono_ns) > self.give_up_ns;
            if !(p.complete() || missing_moved_on || timed_out) {
                break;
            }
            out.push(self.pending.remove(0));
        }
        out
    }

    /// The newest exposure of any camera so far.
    pub fn newest_exposure(&self) -> Option<i64> {
        (self.newest_exposure_ns != i64::MIN).then_some(self.newest_exposure_ns)
    }

    /// Takes every pending pair, complete or not, in exposure order (the end of the stream).
    pub fn drain_all(&mut self) -> Vec<Pair> {
        std::mem::take(&mut self.pending)
    }

    /// Records that the pair at this exposure became a measurement.
    pub fn done(&mut self, exposure_ns: i64) {
        self.done_up_to_ns = self.done_up_to_ns.max(exposure_ns);
    }

    /// Puts back a pair that must wait (for its attitude).
    pub fn hold(&mut self, pair: Pair) {
        self.pending.push(pair);
        self.pending.sort_by_key(|p| p.exposure_ns);
    }
}

/// The attitude at an exposure and how it was obtained.
#[derive(Debug, Clone, Copy)]
pub struct Interpolated {
    pub global_from_hull: Option<Mat3>,
    /// `measurement_status::OK`, `ATTITUDE_EXTRAPOLATED`, `ATTITUDE_STALE` or `NO_ATTITUDE`.
    pub status: u32,
    pub trace: Option<Trace>,
    /// A sample used had no heading (`attitude_flags::NO_HEADING`).
    pub no_heading: bool,
    /// The variance of the attitude used, in units of one sample's variance: (1−f)² + f² for a
    /// slerp at fraction f, the fit's factor when smoothed, 1 when one sample is held.
    pub variance_factor: f64,
    /// The hull's angular rate at the exposure, rad/s, in the hull frame (body rates), when
    /// the samples around it tell: what a rolling shutter's rows are corrected by.
    pub hull_rate_rad_s: Option<Vec3>,
}

impl Interpolated {
    /// A known attitude (tools and tests: the truth).
    pub fn exact(global_from_hull: Mat3) -> Self {
        Self {
            global_from_hull: Some(global_from_hull),
            status: measurement_status::OK,
            trace: None,
            no_heading: false,
            variance_factor: 0.0,
            hull_rate_rad_s: None,
        }
    }

    /// A known attitude and the hull's known angular rate (body rates, rad/s).
    pub fn exact_moving(global_from_hull: Mat3, hull_rate_rad_s: Vec3) -> Self {
        Self { hull_rate_rad_s: Some(hull_rate_rad_s), ..Self::exact(global_from_hull) }
    }
}

/// Half-width of the window over which the hull's rate is fitted, ns: wide enough that a
/// sensor's noise (0.006° a sample at 25 Hz: 0.2°/s between two samples) averages down to a
/// few hundredths of a degree a second, narrow enough that a 5 s swell's rate holds over it.
pub const RATE_HALF_WINDOW_NS: i64 = 150_000_000;

/// Recent attitude samples in time order.
#[derive(Debug)]
pub struct AttitudeBuffer {
    samples: VecDeque<AttitudeSample>,
    wait_ns: i64,
    stale_ns: i64,
    /// Half-width of the local fit that smooths sensor noise (0 = plain slerp).
    smoothing_ns: i64,
}

fn rotation_of(s: &AttitudeSample) -> UnitQuaternion<f64> {
    let [w, x, y, z] = s.global_from_hull_wxyz;
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z))
}

fn valid(s: &AttitudeSample) -> bool {
    let q = s.global_from_hull_wxyz;
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.iter().all(|v| v.is_finite()) && (n - 1.0).abs() < 1e-3
}

impl AttitudeBuffer {
    const CAPACITY: usize = 4096;

    pub fn new(wait_ns: i64, stale_ns: i64) -> Self {
        Self { samples: VecDeque::new(), wait_ns, stale_ns, smoothing_ns: 0 }
    }

    /// Smooths the attitude at an exposure by a local quadratic fit, on rotations, to the
    /// samples within ±`half_window_ns` (sensor noise drops by about √(n/4); a swell's curve is
    /// kept, its odd terms cancelling at the window's centre). Fusion then waits for the samples
    /// up to `t + half_window`.
    pub fn with_smoothing(mut self, half_window_ns: i64) -> Self {
        self.smoothing_ns = half_window_ns.max(0);
        self
    }

    /// The local fit at `t_ns` around the slerped rotation `q`: the rotation vectors of the
    /// samples relative to `q`, fitted per component by `c0 + c1·τ + c2·τ²`; `q·exp(c0)`, and
    /// the variance factor of `c0` (its variance in units of one sample's).
    /// `None` when the window is not covered on both sides.
    fn smoothed(&self, t_ns: i64, q: &UnitQuaternion<f64>) -> Option<(UnitQuaternion<f64>, f64)> {
        let w = self.smoothing_ns;
        let lo = self.samples.partition_point(|s| s.t_ns < t_ns - w);
        let hi = self.samples.partition_point(|s| s.t_ns <= t_ns + w);
        let window: Vec<&AttitudeSample> = self.samples.range(lo..hi).collect();
        let covered = |f: &dyn Fn(i64) -> bool| window.iter().filter(|s| f(s.t_ns - t_ns)).count();
        if window.len() < 5 || covered(&|d| d < -w / 2) == 0 || covered(&|d| d > w / 2) == 0 {
            return None;
        }
        let (mut a, mut b) = (nalgebra::Matrix3::<f64>::zeros(), nalgebra::Matrix3::<f64>::zeros());
        for s in &window {
            let tau = (s.t_ns - t_ns) as f64 / w as f64;
            let x = nalgebra::Vector3::new(1.0, tau, tau * tau);
            let d = (q.inverse() * rotation_of(s)).scaled_axis();
            a += x * x.transpose();
            b += x * d.transpose();
        }
        let a_inv = a.try_inverse()?;
        let c = a_inv * b;
        let c0 = nalgebra::Vector3::new(c[(0, 0)], c[(0, 1)], c[(0, 2)]);
        Some((q * UnitQuaternion::from_scaled_axis(c0), a_inv[(0, 0)]))
    }

    /// The hull's angular rate at `t_ns` (body rates, rad/s): a least-squares line through the
    /// rotation vectors, relative to `q`, of the samples within ±[`RATE_HALF_WINDOW_NS`] (those
    /// that have come; one side only makes it lag by a fraction of the window). `None` with
    /// fewer than 3 samples over at least a tenth of the window.
    fn rate(&self, t_ns: i64, q: &UnitQuaternion<f64>) -> Option<Vec3> {
        let w = RATE_HALF_WINDOW_NS;
        let lo = self.samples.partition_point(|s| s.t_ns < t_ns - w);
        let hi = self.samples.partition_point(|s| s.t_ns <= t_ns + w);
        let window: Vec<&AttitudeSample> = self.samples.range(lo..hi).collect();
        let span = window.last()?.t_ns - window.first()?.t_ns;
        if window.len() < 3 || span < w / 10 {
            return None;
        }
        let taus: Vec<f64> = window.iter().map(|s| (s.t_ns - t_ns) as f64 * 1e-9).collect();
        let mean_tau = taus.iter().sum::<f64>() / taus.len() as f64;
        let (mut stt, mut std) = (0.0, Vec3::zeros());
        for (s, tau) in window.iter().zip(&taus) {
            let d = (q.inverse() * rotation_of(s)).scaled_axis();
            stt += (tau - mean_tau).powi(2);
            std += d * (tau - mean_tau);
        }
        (stt > 0.0).then(|| std / stt)
    }

    /// The newest sample that had arrived by `t_ns` when arrival is its stamp plus
    /// `latency_ns`: what a "latest sample" fusion (no interpolation, no latency correction)
    /// would have used, for comparison.
    pub fn latest_arrived_by(&self, t_ns: i64, latency_ns: i64) -> Option<Mat3> {
        let n = self.samples.partition_point(|s| s.t_ns + latency_ns <= t_ns);
        let s = self.samples.get(n.checked_sub(1)?)?;
        Some(rotation_of(s).to_rotation_matrix().into_inner())
    }

    /// The time of the newest sample.
    pub fn newest_t_ns(&self) -> Option<i64> {
        self.samples.back().map(|s| s.t_ns)
    }

    /// Whether to take more samples now: not when the buffer already reaches `lookahead_ns`
    /// past the newest exposure seen (or is half full before any exposure). A replayed sensor
    /// can run far ahead of the frames; leaving its samples unread makes its publisher wait
    /// (backpressure) instead of pushing out samples that frames still need.
    pub fn wants_more(&self, newest_exposure_ns: Option<i64>, lookahead_ns: i64) -> bool {
        let Some(last) = self.samples.back() else { return true };
        match newest_exposure_ns {
            Some(t) => last.t_ns <= t.saturating_add(lookahead_ns),
            None => self.samples.len() < Self::CAPACITY / 2,
        }
    }

    /// Adds a sample; a non-finite or out-of-order one is dropped (returns false).
    pub fn add(&mut self, s: AttitudeSample) -> bool {
        if !valid(&s) || self.samples.back().is_some_and(|b| b.t_ns >= s.t_ns) {
            return false;
        }
        if self.samples.len() == Self::CAPACITY {
            self.samples.pop_front();
        }
        self.samples.push_back(s);
        true
    }

    /// The attitude at `t_ns`. `None` means "wait": no sample after `t_ns` yet, and the pair has
    /// waited less than the bounded wait.
    pub fn at(&self, t_ns: i64, waited_ns: i64) -> Option<Interpolated> {
        let after = self.samples.partition_point(|s| s.t_ns < t_ns);
        let held = |s: &AttitudeSample, status: u32| Interpolated {
            global_from_hull: Some(rotation_of(s).to_rotation_matrix().into_inner()),
            status,
            trace: Some(s.trace),
            no_heading: s.flags & attitude_flags::NO_HEADING != 0,
            variance_factor: 1.0,
            hull_rate_rad_s: self.rate(t_ns, &rotation_of(s)),
        };
        if let (Some(s1), Some(s0)) = (self.samples.get(after), after.checked_sub(1).and_then(|i| self.samples.get(i)))
        {
            // Bracketed: slerp between the two samples.
            let gap = s1.t_ns - s0.t_ns;
            if gap > self.stale_ns {
                let nearest = if t_ns - s0.t_ns < s1.t_ns - t_ns { s0 } else { s1 };
                return Some(held(nearest, measurement_status::ATTITUDE_STALE));
            }
            let f = if gap > 0 { (t_ns - s0.t_ns) as f64 / gap as f64 } else { 0.0 };
            let mut q = rotation_of(s0).slerp(&rotation_of(s1), f);
            let mut variance_factor = (1.0 - f).powi(2) + f * f;
            let mut no_heading = (s0.flags | s1.flags) & attitude_flags::NO_HEADING != 0;
            if self.smoothing_ns > 0 {
                let reaches = self.samples.back().is_some_and(|b| b.t_ns >= t_ns + self.smoothing_ns);
                if !reaches && waited_ns < self.wait_ns {
                    return None;
                }
                if let Some((smooth, factor)) = self.smoothed(t_ns, &q) {
                    q = smooth;
                    variance_factor = factor;
                    let (lo, hi) = (t_ns - self.smoothing_ns, t_ns + self.smoothing_ns);
                    no_heading |= self
                        .samples
                        .iter()
                        .any(|s| s.t_ns >= lo && s.t_ns <= hi && s.flags & attitude_flags::NO_HEADING != 0);
                }
            }
            return Some(Interpolated {
                global_from_hull: Some(q.to_rotation_matrix().into_inner()),
                status: measurement_status::OK,
                trace: Some(if f < 0.5 { s0.trace } else { s1.trace }),
                no_heading,
                variance_factor,
                hull_rate_rad_s: self.rate(t_ns, &q),
            });
        }
        if let Some(s1) = self.samples.get(after).filter(|s| s.t_ns == t_ns) {
            return Some(held(s1, measurement_status::OK));
        }
        let Some(nearest) = (if after == 0 { self.samples.front() } else { self.samples.back() }) else {
            return (waited_ns >= self.wait_ns).then_some(Interpolated {
                global_from_hull: None,
                status: measurement_status::NO_ATTITUDE,
                trace: None,
                no_heading: false,
                variance_factor: f64::NAN,
                hull_rate_rad_s: None,
            });
        };
        if after > 0 && waited_ns < self.wait_ns {
            return None;
        }
        let status = if (nearest.t_ns - t_ns).abs() <= self.stale_ns {
            measurement_status::ATTITUDE_EXTRAPOLATED
        } else {
            measurement_status::ATTITUDE_STALE
        };
        Some(held(nearest, status))
    }
}

/// Points along an edge at which a rolling shutter's shear is fitted (see [`unroll_shutter`]).
const SHEAR_POINTS: usize = 16;
/// The share of a rolling shutter's correction that σ takes as its doubt, with the edge fits'
/// bows known and without them.
const SHEAR_DOUBT: f64 = 0.15;
const SHEAR_DOUBT_UNKNOWN_BOW: f64 = 0.5;

/// Takes a rolling shutter's motion out of an observation: each row of its frame was exposed
/// `(row / (height − 1) − ½)·readout` from the frame's time, with the hull turned by
/// `rate·that` meanwhile and the camera moved with it by `(rate × centre)·that` (the hull's
/// origin taken as what it turns about; the origin's own heave and sway are not known), so a
/// straight limb comes out sheared. Worked: a yaw of 0.13°/s over a 25 ms readout leans a
/// camera's axis plane by 0.005° by the turn alone; a roll of 3°/s of a camera 15 m up, 42 m
/// from the pile, moves it 25 mm over 30 ms, 0.034°.
///
/// Points along each edge line, over the stretch its fit holds (`edge_ends`), are taken back to
/// where the frame's time would have seen them (the limb's point at the distance of `first`'s
/// axis). A quadratic through them is the shear; the extractor's line, had it been given the
/// points as the frame's time saw them, moves by the quadratic's line and by its curvature
/// times the fit's own response to a bow (`edge_bows`). The axis plane and the edge lines are
/// moved by what that changes (the bisector of the tangent planes, as the extractor makes it).
///
/// Why a quadratic and the fit's response, not two points across the frame: the shear is not
/// linear down the frame (a limb's near rows move more than its far ones), and a line fitted to
/// a curve leans by where its points lie and how they weigh (a ring's gap, the sea's stretch).
/// On clean frames of k7 with a 25 ms readout, the line through two points at a quarter and
/// three quarters of the frame left 0.0056°, a line fitted over the edges' stretch 0.0048°,
/// the fit's response to the bow 0.0019° (0.0005° with a global shutter; BENCHMARKS.md,
/// "The shear through each fit's response to a bow").
fn unroll_shutter(o: &mut AxisObservation, cam: &CameraModel, rate: &Vec3, first: &Fit) {
    let k = cam.intrinsics;
    let h = f64::from(k.height);
    let hull_from_cam = cam.cam_from_hull.transpose();
    let centre = cam.centre_in_hull_mm();
    let ray = |u: f64, v: f64| hull_from_cam * Vec3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
    let pixel = |r: &Vec3| {
        let c = cam.cam_from_hull * r;
        (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy)
    };
    // Where the frame's time would have seen the limb's point at undistorted pixel (u, v).
    let at_frame_time = |(u, v): (f64, f64)| {
        let row = k.distort_pixel(u, v).1;
        let dt = (row / (h - 1.0).max(1.0) - 0.5) * cam.readout_s;
        // Hull at the row's time → hull at the frame's: exp([ω·dt]×), and the camera's
        // centre then lay (ω × c)·dt from where it is at the frame's time.
        let r = (nalgebra::Rotation3::from_scaled_axis(rate * dt) * ray(u, v)).normalize();
        let across = (r - first.axis_hull * r.dot(&first.axis_hull)).norm().max(1e-6);
        let reach_mm = (centre - first.point).cross(&first.axis_hull).norm() / across;
        let p = pixel(&(r * reach_mm + rate.cross(&centre) * dt));
        (p.0.is_finite() && p.1.is_finite()).then_some(p)
    };
    let line = |l: &[f64; 3]| ImageLine { a: l[0], b: l[1], c: l[2] };
    let [l0, l1] = [line(&o.edge_lines[0]), line(&o.edge_lines[1])];
    // Along the way the limbs run: down the rows, or along the columns of a camera on its side.
    let down = l0.runs_down();
    let extent = f64::from(if down { k.height } else { k.width });
    let mut moved = [l0, l1];
    for ((m, ends), bow) in moved.iter_mut().zip(&o.edge_ends).zip(&o.edge_bows) {
        let (from, to) = match (if down { (ends[1], ends[3]) } else { (ends[0], ends[2]) }, ends == &[0.0; 4]) {
            ((a, b), false) if a.is_finite() && b.is_finite() && (b - a).abs() >= 1.0 => (a.min(b), a.max(b)),
            _ => (0.0, extent),
        };
        // The edge's points taken back, as (along, across) from the bow's origin.
        let known_bow = bow != &[0.0; 3] && bow.iter().all(|x| x.is_finite());
        let x0 = if known_bow { bow[0] } else { 0.5 * (from + to) };
        let mut normal = nalgebra::Matrix3::<f64>::zeros();
        let mut rhs = Vec3::zeros();
        for i in 0..SHEAR_POINTS {
            let t = from + (i as f64 + 0.5) / SHEAR_POINTS as f64 * (to - from);
            let Some(p) = m.point_at(t).and_then(at_frame_time) else { return };
            let (x, y) = if down { (p.1 - x0, p.0) } else { (p.0 - x0, p.1) };
            let basis = Vec3::new(1.0, x, x * x / (to - from).powi(2));
            normal += basis * basis.transpose();
            rhs += basis * y;
        }
        // across = a + b·x + c·x²: the line the extractor would have fitted to the points as
        // the frame's time saw them is its own line moved by the quadratic's line, and by c
        // times its response to a bow. Without that response, the line alone.
        let Some(coef) = normal.try_inverse().map(|inv| inv * rhs) else { return };
        let c = coef.z / (to - from).powi(2);
        let (at_x0, slope) = if known_bow {
            (coef.x + c * bow[1], coef.y + c * bow[2])
        } else {
            let mean_sq = (to - from).powi(2) / 12.0;
            (coef.x + c * mean_sq, coef.y)
        };
        let across = |t: f64| at_x0 + slope * (t - x0);
        *m = if down {
            ImageLine::through((across(from), from), (across(to), to))
        } else {
            ImageLine::through((from, across(from)), (to, across(to)))
        };
    }
    let interior = |a: &ImageLine, b: &ImageLine| {
        let (p, q) = (a.point_at(0.5 * extent)?, b.point_at(0.5 * extent)?);
        Some(ray(0.5 * (p.0 + q.0), 0.5 * (p.1 + q.1)))
    };
    let axis_plane = |a: &ImageLine, b: &ImageLine| {
        plumb_model::plane::axis_plane_from_tangents(
            &cam.plane_normal_in_hull(a),
            &cam.plane_normal_in_hull(b),
            &interior(a, b)?,
        )
    };
    let (Some(before), Some(after)) = (axis_plane(&l0, &l1), axis_plane(&moved[0], &moved[1])) else { return };
    let n = Vec3::from(o.plane_normal_hull);
    let sign = if n.dot(&before) < 0.0 { -1.0 } else { 1.0 };
    if let Some(unrolled) = (n + sign * (after - before)).try_normalize(1e-12) {
        // What the model leaves grows with the correction: with the fits' bows known, clean
        // frames of moving scenes were left within 7% of it (k7, lab_move, p4, p8 at 25 ms),
        // so σ takes twice that; without them (the fits' lines alone), half of it.
        let share = if o.edge_bows.iter().all(|b| b != &[0.0; 3]) { SHEAR_DOUBT } else { SHEAR_DOUBT_UNKNOWN_BOW };
        let doubt = share * (unrolled - n.normalize()).norm();
        let cov = Mat3::from_row_slice(&o.plane_normal_cov)
            + (Mat3::identity() - unrolled * unrolled.transpose()) * doubt * doubt;
        o.plane_normal_cov.copy_from_slice(cov.transpose().as_slice());
        o.plane_normal_hull = unrolled.into();
        for (dst, m) in o.edge_lines.iter_mut().zip(&moved) {
            *dst = [m.a, m.b, m.c];
        }
    }
}

/// 1σ of the inclination (= of the verticality), degrees, for a unit global axis with
/// direction covariance `cov`.
pub fn inclination_sigma_deg(axis: &Vec3, cov: &Mat3) -> f64 {
    let h = axis.x.hypot(axis.y);
    let var = if h > 1e-9 {
        // The unit vector in which the inclination grows.
        let e = Vec3::new(axis.z * axis.x / h, axis.z * axis.y / h, -h);
        (e.transpose() * cov * e)[(0, 0)]
    } else {
        // Vertical: the inclination grows in any horizontal direction; take the worst.
        let m = cov.fixed_view::<2, 2>(0, 0).into_owned();
        m.symmetric_eigenvalues().max()
    };
    var.max(0.0).sqrt().to_degrees()
}

/// 1σ of the azimuth of `axis` (upward, global) with covariance `cov`, degrees: the axis's
/// spread across its lean (horizontal, at right angles to it) over the lean's own size, the
/// sine of the inclination. Capped at 180°: a pile vertical within its σ leans any way.
pub fn azimuth_sigma_deg(axis: &Vec3, cov: &Mat3) -> f64 {
    let h = axis.x.hypot(axis.y);
    let across = Vec3::new(-axis.y, axis.x, 0.0) / h.max(f64::MIN_POSITIVE);
    let spread = (across.transpose() * cov * across)[(0, 0)].max(0.0).sqrt();
    if h > 0.0 && spread < std::f64::consts::PI * h {
        (spread / h).to_degrees()
    } else {
        180.0
    }
}

/// What fusion checks and adds to the uncertainty (the fusion node's keys).
#[derive(Debug, Clone, Copy)]
pub struct SolveParams {
    /// Planes meeting at an angle whose sine is below this are degenerate.
    pub min_sine: f64,
    /// The attitude sensor's noise per sample, 1σ, radians (roll, pitch, yaw).
    pub attitude_sigma_rad: [f64; 3],
    /// The attitude sensor's bias, 1σ, radians (roll, pitch, yaw): the same in every sample.
    pub attitude_bias_rad: [f64; 3],
    /// The cameras' implied radii may differ by this share of the radius ...
    pub radius_tolerance: f64,
    /// ... or by this many pixels of apparent width in the narrower view, whichever is more.
    pub radius_tolerance_px: f64,
    /// The pile's diameter when known (mm): each camera's implied radius must match it too.
    pub pile_diameter_mm: Option<f64>,
    /// A measurement whose σ is over this (degrees) is `imprecise`, not ok.
    ///
    /// Why 0.01°: ok promises what plumb claims, an error within 0.02°, and at this σ that is
    /// 2σ (at 0.015° it was 1.3σ: o6, a 1 Mpx view of a small pile, had one pair ok at σ
    /// 0.0146° and 0.034° off, honestly 2.3σ). Of the catalogue's 83 scenes and the other
    /// renderer's 16 cases only o6 has ok pairs with σ over 0.01° (BENCHMARKS.md, "The
    /// precision gate at 0.01°"); 3σ stays within an eighth of a 0.25° tolerance.
    pub max_sigma_deg: f64,
}

impl Default for SolveParams {
    fn default() -> Self {
        Self {
            min_sine: 5f64.to_radians().sin(),
            attitude_sigma_rad: [0.0; 3],
            attitude_bias_rad: [0.0; 3],
            radius_tolerance: 0.015,
            radius_tolerance_px: 2.5,
            pile_diameter_mm: None,
            max_sigma_deg: 0.01,
        }
    }
}

/// A plane further than this (in its σ) from the axis of the others leaves the measurement,
/// when three or more cameras are left to measure with.
pub const OUTLIER_SIGMAS: f64 = 5.0;

/// The axis as the cameras in use see it together.
struct Fit {
    /// Unit axis, hull frame.
    axis_hull: Vec3,
    /// Its covariance from the planes (extractor and calibration).
    cov_dir: Mat3,
    /// Per camera in use: the plane's distance from the axis, in its σ.
    residual_sigmas: Vec<f64>,
    /// The axis line's point nearest the hull origin, hull frame, mm.
    point: Vec3,
}

/// Uncertainty of an observation's plane: the extractor's, and the camera's orientation (a
/// rotation δ of the camera turns its plane's normal by δ × n).
fn plane_cov(o: &AxisObservation, cam: &CameraModel) -> Mat3 {
    let n = Vec3::from(o.plane_normal_hull);
    let s = cam.rotation_sigma_rad;
    Mat3::from_row_slice(&o.plane_normal_cov) + s * s * (Mat3::identity() * n.norm_squared() - n * n.transpose())
}

/// The weighted intersection of the planes of the cameras `used` (indexes into `obs` and
/// `cameras`), or why there is none.
fn fit(used: &[usize], obs: &[AxisObservation], cameras: &[CameraModel], p: &SolveParams) -> Result<Fit, String> {
    let normals: Vec<Vec3> = used.iter().map(|&i| Vec3::from(obs[i].plane_normal_hull)).collect();
    let covs: Vec<Mat3> = used.iter().map(|&i| plane_cov(&obs[i], &cameras[i])).collect();
    let centres: Vec<Vec3> = used.iter().map(|&i| cameras[i].centre_in_hull_mm()).collect();
    let mut sine = 0.0f64;
    for (k, a) in normals.iter().enumerate() {
        for b in &normals[k + 1..] {
            sine = sine.max(plane_intersection_sine(a, b));
        }
    }
    let degenerate = |sine: f64| format!("the axis planes meet at {:.2}°", sine.clamp(0.0, 1.0).asin().to_degrees());
    // A NaN sine is degenerate too.
    if sine.is_nan() || sine < p.min_sine {
        return Err(degenerate(sine));
    }
    let planes = axis_from_planes_weighted(&normals, &covs).ok_or_else(|| degenerate(sine))?;
    let point = point_on_axis(&normals, &centres, &planes.axis, &Vec3::zeros()).ok_or_else(|| degenerate(sine))?;
    Ok(Fit { axis_hull: planes.axis, cov_dir: planes.cov, residual_sigmas: planes.residual_sigmas, point })
}

/// The pile's radius a camera implies, mm: the distance from the camera to the axis line times
/// the sine of its apparent half-angle; and its apparent width, px. `None` when the observation
/// gives no size (an integrator's own extractor may not).
fn implied_radius(o: &AxisObservation, cam: &CameraModel, f: &Fit) -> Option<(f64, f64)> {
    let d = (cam.centre_in_hull_mm() - f.point).cross(&f.axis_hull).norm();
    let (radius, width) = (d * o.half_angle_rad.sin(), 2.0 * o.half_angle_rad * cam.intrinsics.fx);
    (o.half_angle_rad > 0.0 && radius.is_finite() && radius > 0.0 && width.is_finite()).then_some((radius, width))
}

/// Whether two radii agree within the share `tolerance`, or `tolerance_px` of apparent width
/// in the narrower view.
fn radii_agree(a: f64, b: f64, width_px: f64, p: &SolveParams) -> bool {
    let mean = 0.5 * (a + b);
    let share = p.radius_tolerance.max(p.radius_tolerance_px / width_px.max(1.0));
    (a - b).abs() <= share * mean
}

/// How far a tangent plane may lean off the axis, in its σ (√2 × its camera's axis plane's:
/// the axis plane is the mean of two).
pub const PARALLEL_SIGMAS: f64 = 5.0;

/// Why one of an observation's silhouette edges is not the pile's, if it is not: each tangent
/// plane of a cylinder holds a line of its surface, so it is parallel to the axis. An edge
/// that followed something else over part of its height (a wire closing on the limb, a far
/// tower beside it), straight but at an angle to the limb, leans its plane off the axis, and
/// its camera's axis plane with it; the axis then lies in that leaning axis plane, and the
/// tangent planes are off it by the half-angle's share of the lean.
fn edge_off_parallel(o: &AxisObservation, cam: &CameraModel, f: &Fit) -> Option<String> {
    let axis = f.axis_hull.try_normalize(1e-12)?;
    let cov = Mat3::from_row_slice(&o.plane_normal_cov);
    let sigma = std::f64::consts::SQRT_2 * cov.trace().max(0.0).sqrt();
    if !(sigma.is_finite() && sigma > 0.0) {
        return None;
    }
    // The axis lies in the camera's axis plane, so both tangent planes lean by the same angle:
    // which edge is not the pile's, this cannot tell.
    let lean = o
        .edge_lines
        .iter()
        .filter_map(|l| cam.plane_normal_in_hull(&ImageLine { a: l[0], b: l[1], c: l[2] }).try_normalize(1e-12))
        .map(|n| n.dot(&axis).clamp(-1.0, 1.0).asin().abs())
        .fold(0.0, f64::max);
    (lean > PARALLEL_SIGMAS * sigma).then(|| {
        format!(
            "camera {}'s edges lean {:.3}° off the axis ({:.0}σ): one is not the pile's",
            o.camera,
            lean.to_degrees(),
            lean / sigma
        )
    })
}

/// Whether the cameras `used` see one pile on the fitted axis: every plane within
/// [`OUTLIER_SIGMAS`] of it, the implied radii in agreement, and with the configured diameter.
fn agreement(
    used: &[usize],
    obs: &[AxisObservation],
    cameras: &[CameraModel],
    f: &Fit,
    p: &SolveParams,
) -> Result<(), String> {
    let worst = f.residual_sigmas.iter().map(|r| r.abs()).fold(0.0, f64::max);
    if worst > OUTLIER_SIGMAS {
        return Err(format!("the planes do not meet in one line: one is {worst:.1}σ off the axis"));
    }
    if let Some(why) = used.iter().find_map(|&i| edge_off_parallel(&obs[i], &cameras[i], f)) {
        return Err(why);
    }
    // An observation without an apparent size cannot be checked this way.
    if used.iter().any(|&i| obs[i].half_angle_rad <= 0.0) {
        return Ok(());
    }
    let Some(sizes) = used.iter().map(|&i| implied_radius(&obs[i], &cameras[i], f)).collect::<Option<Vec<_>>>() else {
        return Err("the axis planes do not give one pile in front of the cameras".into());
    };
    let (lo, hi) = sizes.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), (r, _)| (lo.min(*r), hi.max(*r)));
    let narrow = sizes.iter().map(|(_, w)| *w).fold(f64::INFINITY, f64::min);
    if !radii_agree(lo, hi, narrow, p) {
        return Err(format!("diameter {:.0} mm vs {:.0} mm", 2.0 * lo, 2.0 * hi));
    }
    if let Some(d) = p.pile_diameter_mm {
        if let Some((r, _)) = sizes.iter().find(|(r, w)| !radii_agree(*r, d / 2.0, *w, p)) {
            return Err(format!("diameter {:.0} mm, the pile's is {d:.0} mm", 2.0 * r));
        }
    }
    Ok(())
}

/// The measurement of one pair with the attitude at its exposure. Its status is the first check
/// that fails, in this order: each camera's observation, the planes' angle, the cameras'
/// agreement on the pile, the attitude. Angles are computed whenever the geometry allows (the
/// node compares them with a "latest sample" fusion); [`null_unless_ok`] then clears them.
///
/// A rig of three or more cameras measures with any two or more of them: a camera whose
/// observation failed is left out, and so is the one camera (if only one does) whose leaving
/// makes the others agree. The measurement is then flagged
/// [`measurement_flags::CAMERAS_LEFT_OUT`], and each camera's `used` says which.
pub fn measure(pair: &Pair, cameras: &[CameraModel], att: &Interpolated, p: &SolveParams) -> PileMeasurement {
    let nan3 = [f64::NAN; 3];
    let mut m = PileMeasurement {
        t_ns: pair.exposure_ns,
        verticality_deg: f64::NAN,
        roll_deg: f64::NAN,
        pitch_deg: f64::NAN,
        inclination_deg: f64::NAN,
        azimuth_deg: f64::NAN,
        axis_global: nan3,
        axis_hull: nan3,
        sigma_deg: f64::NAN,
        azimuth_sigma_deg: f64::NAN,
        attitude_deg: nan3,
        latest_sample_deg: nan3,
        ..PileMeasurement::default()
    };
    for (i, q) in m.cameras.iter_mut().enumerate().take(MAX_CAMERAS) {
        *q = match pair.obs.get(i).copied().flatten() {
            Some(o) => CameraQuality {
                residual_rms_px: o.residual_rms_px,
                inliers: o.inliers,
                status: o.status,
                frame_seq: o.seq,
                coverage: o.coverage,
                detail: o.detail,
                ..CameraQuality::default()
            },
            None => CameraQuality {
                residual_rms_px: f64::NAN,
                status: u32::MAX,
                frame_seq: u64::MAX,
                coverage: f64::NAN,
                detail: fixed_text("no frame paired"),
                ..CameraQuality::default()
            },
        };
    }
    if att.no_heading {
        m.flags |= measurement_flags::NO_HEADING;
    }
    let fail = |m: &mut PileMeasurement, status: u32, detail: String| {
        m.status = status;
        m.detail = fixed_text(&detail);
    };
    let n = pair.obs.len().min(cameras.len()).min(MAX_CAMERAS);
    let mut obs: Vec<AxisObservation> = pair.obs[..n].iter().map(|o| o.unwrap_or_default()).collect();
    let mut used: Vec<usize> = (0..n).filter(|&i| pair.obs[i].is_some_and(|o| o.status == axis_status::OK)).collect();
    if used.len() < 2 {
        let lost = pair.obs.iter().position(|o| o.is_none_or(|o| o.status != axis_status::OK));
        let i = lost.unwrap_or(0);
        m.status_camera = i as u32;
        let (status, detail) = match pair.obs.get(i).copied().flatten() {
            None => (measurement_status::CAMERA_LOST, "no frame of this camera paired".to_string()),
            Some(o) => {
                let status = match o.status {
                    axis_status::PILE_NOT_FOUND => measurement_status::PILE_NOT_FOUND,
                    axis_status::POOR_FIT => measurement_status::POOR_FIT,
                    axis_status::BAD_FRAME => measurement_status::BAD_FRAME,
                    _ => measurement_status::CAMERA_LOST,
                };
                (status, text_of(&o.detail))
            }
        };
        fail(&mut m, status, detail);
        return m;
    }
    // The cameras must see one pile: each plane on the axis of the others, and the radius each
    // implies against the others and the configured diameter. With three or more in use, a
    // camera is left out when it is the only one whose leaving makes the rest agree; otherwise
    // (and always with two) the disagreement is the measurement's status.
    // A rolling shutter's rows, each turned back to the frame's time; the limbs' distances
    // (for the cameras' own motion over the readout) from a fit of the frames as they came.
    if let Some(rate) = att.hull_rate_rad_s.filter(|_| used.iter().any(|&i| cameras[i].readout_s > 0.0)) {
        if let Ok(first) = fit(&used, &obs, cameras, p) {
            for &i in &used {
                if cameras[i].readout_s > 0.0 {
                    unroll_shutter(&mut obs[i], &cameras[i], &rate, &first);
                }
            }
        }
    }
    let obs = obs;
    let fit_and_check = |used: &[usize]| -> Result<(Fit, Result<(), String>), String> {
        let f = fit(used, &obs, cameras, p)?;
        let checked = agreement(used, &obs, cameras, &f, p);
        Ok((f, checked))
    };
    let mut inconsistent = None;
    let f = loop {
        let (f, checked) = match fit_and_check(&used) {
            Ok(v) => v,
            Err(why) => {
                fail(&mut m, measurement_status::DEGENERATE_GEOMETRY, why);
                return m;
            }
        };
        let Err(why) = checked else { break f };
        let agree_without = |k: usize| {
            let rest: Vec<usize> = used.iter().copied().filter(|&i| i != used[k]).collect();
            matches!(fit_and_check(&rest), Ok((_, Ok(()))))
        };
        let culprits: Vec<usize> =
            if used.len() >= 3 { (0..used.len()).filter(|&k| agree_without(k)).collect() } else { vec![] };
        match culprits.as_slice() {
            [k] => {
                let i = used.remove(*k);
                m.cameras[i].detail = fixed_text(&format!("left out: {why}"));
            }
            _ => {
                inconsistent = Some(why);
                break f;
            }
        }
    };
    if used.len() < n {
        m.flags |= measurement_flags::CAMERAS_LEFT_OUT;
    }
    for &i in &used {
        m.cameras[i].used = 1;
    }
    for ((q, o), cam) in m.cameras.iter_mut().zip(&pair.obs[..n]).zip(cameras) {
        if let Some((radius, _)) = o.and_then(|o| implied_radius(&o, cam, &f)) {
            q.radius_mm = radius;
        }
    }
    // Where the axis stands only when every camera in use gave the pile a size there.
    if used.iter().all(|&i| m.cameras[i].radius_mm.is_finite()) {
        m.axis_point_hull_mm = f.point.into();
    }
    let mut axis_hull = f.axis_hull;
    let Some(r) = att.global_from_hull else {
        let (status, detail) = match inconsistent {
            Some(why) => (measurement_status::INCONSISTENT_CAMERAS, why),
            None => (att.status, "no attitude near the exposure".into()),
        };
        fail(&mut m, status, detail);
        return m;
    };
    let e = plumb_model::EulerDeg::from_global_from_hull(&r);
    m.attitude_deg = [e.roll_deg, e.pitch_deg, e.yaw_deg];
    if (r * axis_hull).z < 0.0 {
        axis_hull = -axis_hull;
    }
    let axis_global = upward(&(r * axis_hull));
    let Some(angles) = PileAngles::from_axis_global(&axis_global) else {
        fail(&mut m, measurement_status::DEGENERATE_GEOMETRY, "no axis direction".into());
        return m;
    };
    let cov_dir = f.cov_dir;
    let mut cov_g = r * cov_dir * r.transpose();
    // The attitude's error: a roll error turns the axis about Rz·Ry·x̂, pitch about Rz·ŷ, yaw
    // about ẑ. Its noise is scaled by how the samples were combined; its bias is in them all.
    let noise_factor =
        if att.variance_factor.is_finite() && att.variance_factor > 0.0 { att.variance_factor } else { 0.0 };
    let rz = plumb_model::rotation_from_euler_deg(0.0, 0.0, e.yaw_deg);
    let ry = plumb_model::rotation_from_euler_deg(0.0, e.pitch_deg, 0.0);
    let axes = [rz * ry * Vec3::x(), rz * Vec3::y(), Vec3::z()];
    for ((g, s), b) in axes.iter().zip(p.attitude_sigma_rad).zip(p.attitude_bias_rad) {
        let d = g.cross(&axis_global);
        cov_g += d * d.transpose() * (s * s * noise_factor + b * b);
    }
    m.sigma_deg = inclination_sigma_deg(&axis_global, &cov_g);
    m.azimuth_sigma_deg = azimuth_sigma_deg(&axis_global, &cov_g);
    m.verticality_deg = angles.verticality_deg;
    m.roll_deg = angles.roll_deg;
    m.pitch_deg = angles.pitch_deg;
    m.inclination_deg = angles.inclination_deg;
    m.azimuth_deg = angles.azimuth_deg;
    m.axis_global = axis_global.into();
    m.axis_hull = axis_hull.into();
    match inconsistent {
        Some(why) => fail(&mut m, measurement_status::INCONSISTENT_CAMERAS, why),
        None if att.status != measurement_status::OK => {
            let why = match att.status {
                measurement_status::ATTITUDE_EXTRAPOLATED => "no attitude sample after the exposure",
                _ => "the nearest attitude sample is too far from the exposure",
            };
            fail(&mut m, att.status, why.into());
        }
        // A NaN σ is not under the limit either.
        None if m.sigma_deg.is_nan() || m.sigma_deg > p.max_sigma_deg => {
            let why = format!("σ {:.3}° over the limit {:.3}°", m.sigma_deg, p.max_sigma_deg);
            fail(&mut m, measurement_status::IMPRECISE, why);
        }
        None => m.status = measurement_status::OK,
    }
    m
}

/// The pile's apparent width in the narrowest view of the cameras the measurement used, px
/// (how finely its radius can be told).
pub fn narrowest_width_px(pair: &Pair, cameras: &[CameraModel], m: &PileMeasurement) -> f64 {
    pair.obs
        .iter()
        .zip(cameras)
        .zip(&m.cameras)
        .filter_map(|((o, c), q)| o.filter(|_| q.used == 1).map(|o| 2.0 * o.half_angle_rad * c.intrinsics.fx))
        .fold(f64::INFINITY, f64::min)
}

/// Clears the angles, axes and σ of a measurement that is not ok: only an ok measurement
/// carries numbers a crew could act on (they are `null` in JSON).
pub fn null_unless_ok(m: &mut PileMeasurement) {
    if m.status == measurement_status::OK {
        return;
    }
    for v in [
        &mut m.verticality_deg,
        &mut m.roll_deg,
        &mut m.pitch_deg,
        &mut m.inclination_deg,
        &mut m.azimuth_deg,
        &mut m.sigma_deg,
        &mut m.azimuth_sigma_deg,
    ] {
        *v = f64::NAN;
    }
    m.axis_global = [f64::NAN; 3];
    m.axis_hull = [f64::NAN; 3];
    m.axis_point_hull_mm = [f64::NAN; 3];
    m.latest_sample_deg = [f64::NAN; 3];
}

/// The pile over recent measurements, its radius and where its axis is in the hull frame: a
/// measurement whose radius jumps away from their median, or whose axis moved by more than half
/// the radius (and 250 mm), is not the pile seen before (another edge was taken), so it is
/// flagged.
#[derive(Debug)]
pub struct PileHistory {
    recent: VecDeque<(f64, Vec3)>,
    len: usize,
}

impl PileHistory {
    /// Fewest measurements before the check applies.
    const MIN: usize = 5;

    pub fn new(len: usize) -> Self {
        Self { recent: VecDeque::new(), len: len.max(Self::MIN) }
    }

    /// Checks a measurement whose cameras agreed (status ok, or an attitude status) against the
    /// history, flags it `INCONSISTENT_FRAMES` when the pile jumped, and remembers it.
    pub fn check(&mut self, m: &mut PileMeasurement, widths_px: f64, p: &SolveParams) {
        let vision_ok = matches!(
            m.status,
            measurement_status::OK
                | measurement_status::IMPRECISE
                | measurement_status::ATTITUDE_EXTRAPOLATED
                | measurement_status::ATTITUDE_STALE
                | measurement_status::NO_ATTITUDE
        );
        let used: Vec<f64> = m.cameras.iter().filter(|q| q.used == 1).map(|q| q.radius_mm).collect();
        let radius = used.iter().sum::<f64>() / used.len() as f64;
        let point = Vec3::from(m.axis_point_hull_mm);
        if !vision_ok || !radius.is_finite() || !point.iter().all(|v| v.is_finite()) {
            return;
        }
        if self.recent.len() >= Self::MIN {
            let median = |f: &dyn Fn(&(f64, Vec3)) -> f64| {
                let mut v: Vec<f64> = self.recent.iter().map(f).collect();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            let r = median(&|e| e.0);
            let at = Vec3::new(median(&|e| e.1.x), median(&|e| e.1.y), median(&|e| e.1.z));
            let moved = (point - at).norm();
            let n = self.recent.len();
            if !radii_agree(radius, r, widths_px, p) {
                m.status = measurement_status::INCONSISTENT_FRAMES;
                m.detail =
                    fixed_text(&format!("diameter {:.0} mm, {:.0} mm in the last {n} frames", 2.0 * radius, 2.0 * r));
            } else if moved > (0.5 * r).max(250.0) {
                m.status = measurement_status::INCONSISTENT_FRAMES;
                m.detail = fixed_text(&format!("the axis moved {moved:.0} mm against the last {n} frames"));
            }
        }
        if self.recent.len() == self.len {
            self.recent.pop_front();
        }
        self.recent.push_back((radius, point));
    }
}

/// Verticality, roll and pitch of a measurement's hull axis under another attitude (for the
/// "latest sample" comparison); NaN when there is none.
pub fn angles_with(m: &PileMeasurement, global_from_hull: Option<&Mat3>) -> [f64; 3] {
    let axis = Vec3::from(m.axis_hull);
    match global_from_hull.and_then(|r| PileAngles::from_axis_global(&(r * axis))) {
        Some(a) => [a.verticality_deg, a.roll_deg, a.pitch_deg],
        None => [f64::NAN; 3],
    }
}

/// `R_sg` of a rotation matrix as a checked rotation (for tests and tools).
pub fn as_rotation(m: &Mat3) -> Rotation3<f64> {
    Rotation3::from_matrix(m)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(t_ns: i64, roll_deg: f64) -> AttitudeSample {
        let r = plumb_model::rotation_from_euler_deg(roll_deg, 0.0, 0.0);
        let q = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        AttitudeSample { t_ns, global_from_hull_wxyz: [q.w, q.i, q.j, q.k], ..AttitudeSample::default() }
    }

    #[test]
    fn the_azimuths_sigma_is_the_spread_of_the_lean_direction_and_any_way_when_near_vertical() {
        // Axes drawn about a lean of 0.5° towards 30° with 0.01° of isotropic spread: the
        // azimuth's spread is 0.01/0.5 rad, 1.15°, and what the function says.
        let (incl, az) = (0.5f64.to_radians(), 30f64.to_radians());
        let axis = Vec3::new(incl.sin() * az.sin(), incl.sin() * az.cos(), incl.cos());
        let s = 0.01f64.to_radians();
        let cov = (Mat3::identity() - axis * axis.transpose()) * (s * s);
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut uniform = || {
            seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            ((seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let mut gauss = || (-2.0 * uniform().ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos();
        let (e1, e2) = (Vec3::new(az.cos(), -az.sin(), 0.0), axis.cross(&Vec3::new(az.cos(), -az.sin(), 0.0)));
        let n = 20_000;
        let azimuths: Vec<f64> = (0..n)
            .map(|_| {
                let a = axis + e1 * (s * gauss()) + e2 * (s * gauss());
                a.x.atan2(a.y).to_degrees()
            })
            .collect();
        let mean = azimuths.iter().sum::<f64>() / n as f64;
        let spread = (azimuths.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        let said = azimuth_sigma_deg(&axis, &cov);
        assert!((said - 1.146).abs() < 0.01, "{said}");
        assert!((spread / said - 1.0).abs() < 0.03, "drawn {spread}°, said {said}°");
        // A lean of 0.002° with 0.01° of spread points any way.
        let near = Vec3::new(0.0, 0.002f64.to_radians(), 1.0).normalize();
        assert_eq!(azimuth_sigma_deg(&near, &cov), 180.0);
        assert_eq!(azimuth_sigma_deg(&Vec3::z(), &cov), 180.0);
    }

    #[test]
    fn smoothing_keeps_a_swell_and_drops_noise() {
        let mut noise = 0x1234_5678u64;
        let mut next = || {
            noise ^= noise << 13;
            noise ^= noise >> 7;
            noise ^= noise << 17;
            (noise % 2001) as f64 / 1000.0 - 1.0
        };
        let roll = |t: f64| 3.0 * (std::f64::consts::TAU * t / 6.0).sin();
        let (mut plain, mut smooth) =
            (AttitudeBuffer::new(0, 1_000_000_000), AttitudeBuffer::new(0, 1_000_000_000).with_smoothing(250_000_000));
        for k in 0..200 {
            let t = k as f64 / 20.0;
            let s = sample((t * 1e9) as i64, roll(t) + 0.02 * next());
            plain.add(s);
            smooth.add(s);
        }
        let (mut e_plain, mut e_smooth, mut n) = (0.0f64, 0.0f64, 0.0f64);
        let mut clean = AttitudeBuffer::new(0, 1_000_000_000).with_smoothing(250_000_000);
        for k in 0..200 {
            let t = k as f64 / 20.0;
            clean.add(sample((t * 1e9) as i64, roll(t)));
        }
        let mut bias = 0.0f64;
        for k in 20..180 {
            let t = k as f64 / 20.0 + 0.013;
            let truth = roll(t);
            let at = |b: &AttitudeBuffer| {
                plumb_model::EulerDeg::from_global_from_hull(
                    &b.at((t * 1e9) as i64, i64::MAX).unwrap().global_from_hull.unwrap(),
                )
                .roll_deg
            };
            e_plain += (at(&plain) - truth).powi(2);
            e_smooth += (at(&smooth) - truth).powi(2);
            bias = bias.max((at(&clean) - truth).abs());
            n += 1.0;
        }
        let (e_plain, e_smooth) = ((e_plain / n).sqrt(), (e_smooth / n).sqrt());
        assert!(e_smooth < 0.7 * e_plain, "RMS smoothed {e_smooth:.4}° vs plain {e_plain:.4}°");
        assert!(bias < 0.002, "the swell's curve is kept: {bias:.4}°");
    }

    #[test]
    fn the_hulls_rate_comes_from_the_samples_around_the_exposure() {
        // A roll of 2°/s sampled at 50 Hz: the rate is the hull's x, 2°/s, at any exposure
        // the samples reach (one side only near the newest); none from a single sample.
        let mut b = AttitudeBuffer::new(100_000_000, 1_000_000_000);
        b.add(sample(0, 0.0));
        assert_eq!(b.at(0, 0).and_then(|i| i.hull_rate_rad_s), None);
        for k in 1..=20 {
            b.add(sample(k * 20_000_000, 2.0 * k as f64 * 0.02));
        }
        for t_ns in [200_000_000, 390_000_000] {
            let rate = b.at(t_ns, 0).and_then(|i| i.hull_rate_rad_s).unwrap();
            let want = Vec3::new(2.0f64.to_radians(), 0.0, 0.0);
            assert!((rate - want).norm() < 1e-9, "{t_ns}: {rate:?}");
        }
    }

    #[test]
    fn interpolates_on_rotations_and_flags_what_it_cannot_bracket() {
        let mut b = AttitudeBuffer::new(100, 1_000);
        assert!(b.at(0, 0).is_none(), "waits for a first sample");
        assert_eq!(b.at(0, 100).map(|i| i.status), Some(measurement_status::NO_ATTITUDE));
        b.add(sample(0, 0.0));
        b.add(sample(100, 2.0));
        assert!(!b.add(sample(50, 9.0)), "out of order is dropped");
        let mid = b.at(25, 0).unwrap();
        assert_eq!(mid.status, measurement_status::OK);
        let e = plumb_model::EulerDeg::from_global_from_hull(&mid.global_from_hull.unwrap());
        assert!((e.roll_deg - 0.5).abs() < 1e-9, "{e:?}");
        assert!(b.at(150, 10).is_none(), "waits for the sample after the exposure");
        assert_eq!(b.at(150, 100).unwrap().status, measurement_status::ATTITUDE_EXTRAPOLATED);
        assert_eq!(b.at(5_000, 100).unwrap().status, measurement_status::ATTITUDE_STALE);
        let mut nan = sample(200, 0.0);
        nan.global_from_hull_wxyz[0] = f64::NAN;
        assert!(!b.add(nan));
    }

    /// Cameras at `centres` (hull frame, mm) seeing a vertical pile of radius `r` through
    /// (0, 30 m, 0): their cameras and observations (axis planes and apparent half-angles).
    fn rig(centres: &[Vec3], r: f64) -> (Vec<CameraModel>, Vec<AxisObservation>) {
        let k = plumb_model::camera::Intrinsics {
            width: 2048,
            height: 4096,
            fx: 7360.0,
            fy: 7360.0,
            cx: 1024.0,
            cy: 2048.0,
            dist: [0.0; 5],
        };
        let pile = Vec3::new(0.0, 30_000.0, 0.0);
        let mut cams = Vec::new();
        let mut obs = Vec::new();
        for (i, c) in centres.iter().enumerate() {
            cams.push(CameraModel::new(k, Mat3::identity(), -c).unwrap());
            let to = pile - c;
            let d = Vec3::new(to.x, to.y, 0.0).norm();
            obs.push(AxisObservation {
                camera: i as u32,
                plane_normal_hull: to.cross(&Vec3::z()).normalize().into(),
                half_angle_rad: (r / d).asin(),
                ..AxisObservation::default()
            });
        }
        (cams, obs)
    }

    fn pair_of(obs: &[AxisObservation]) -> Pair {
        Pair { exposure_ns: 0, obs: obs.iter().map(|o| Some(*o)).collect(), arrived_mono_ns: 0 }
    }

    #[test]
    fn a_camera_still_starting_holds_its_pairs_back_within_the_grace() {
        let one = |exposure_ns: i64, cams: [bool; 2]| Pair {
            exposure_ns,
            obs: cams.iter().map(|c| c.then(AxisObservation::default)).collect(),
            arrived_mono_ns: 0,
        };
        let mut s = StartUp::new(2, 1_000);
        s.saw(0, 0, 100);
        assert!(s.holds_back(&one(0, [true, false]), 500), "the right camera has not been heard from");
        // The right camera's first exposure is 300: earlier pairs without it are its start-up,
        // later ones lost it.
        s.saw(1, 300, 600);
        assert!(s.holds_back(&one(200, [true, false]), 700));
        assert!(!s.holds_back(&one(400, [true, false]), 700), "streaming, then missing: lost");
        assert!(!s.holds_back(&one(200, [true, false]), 1_100), "after the grace it is lost");
        assert_eq!(s.held_back, 2);
        assert_eq!(s.unheard().count(), 0);
        // A camera never heard from is lost once the grace is over.
        let mut s = StartUp::new(2, 1_000);
        s.saw(1, 0, 0);
        assert!(!s.holds_back(&one(0, [false, true]), 1_000));
        assert_eq!(s.unheard().collect::<Vec<_>>(), [0]);
        // A grace of 0 (replays) never holds back.
        let mut s = StartUp::new(2, 0);
        s.saw(0, 0, 0);
        assert!(!s.holds_back(&one(0, [true, false]), 0));
    }

    #[test]
    fn three_cameras_measure_without_a_blinded_or_a_stray_one() {
        let p = SolveParams::default();
        let att = Interpolated::exact(Mat3::identity());
        let centres = [Vec3::new(-30_000.0, 0.0, 0.0), Vec3::new(30_000.0, 0.0, 0.0), Vec3::new(0.0, -10_000.0, 0.0)];
        // 10 µrad of plane noise, so a plane's distance from the axis has a scale.
        let noisy = |obs: &mut [AxisObservation]| {
            for o in obs {
                let n = Vec3::from(o.plane_normal_hull);
                let c = (Mat3::identity() - n * n.transpose()) * 1e-10;
                o.plane_normal_cov.copy_from_slice(c.transpose().as_slice());
            }
        };
        let (cams, mut obs) = rig(&centres, 2500.0);
        noisy(&mut obs);
        let all = measure(&pair_of(&obs), &cams, &att, &p);
        assert_eq!(all.status, measurement_status::OK, "{}", text_of(&all.detail));
        assert_eq!(all.flags & measurement_flags::CAMERAS_LEFT_OUT, 0);
        assert!(all.cameras[..3].iter().all(|q| q.used == 1) && all.cameras[3].used == 0);
        // (Two cameras 90° apart give the same σ in every direction; the third narrows one of
        // them, which the worst-direction σ of a vertical pile does not show.)
        let two = measure(&pair_of(&obs[..2]), &cams[..2], &att, &p);
        assert!(all.sigma_deg <= two.sigma_deg * (1.0 + 1e-9), "{} vs {}", all.sigma_deg, two.sigma_deg);

        // Blinded: the middle camera sees nothing, the other two still measure, flagged.
        let mut blind = obs.clone();
        blind[2].status = axis_status::PILE_NOT_FOUND;
        let m = measure(&pair_of(&blind), &cams, &att, &p);
        assert_eq!(m.status, measurement_status::OK, "{}", text_of(&m.detail));
        assert_ne!(m.flags & measurement_flags::CAMERAS_LEFT_OUT, 0);
        assert_eq!([m.cameras[0].used, m.cameras[1].used, m.cameras[2].used], [1, 1, 0]);
        assert!((m.verticality_deg - 90.0).abs() < 1e-9);
        // Lost altogether: the same.
        let lost = measure(&Pair { obs: vec![Some(obs[0]), Some(obs[1]), None], ..pair_of(&obs) }, &cams, &att, &p);
        assert_eq!(lost.status, measurement_status::OK);
        assert_eq!(lost.cameras[2].used, 0);

        // Stray: one camera took another edge (its plane tilted 0.03°, 50σ). Three planes show that
        // they disagree but not which one is wrong (any two meet), so it is not ok ...
        let tilt = |o: &mut AxisObservation| {
            let n = Vec3::from(o.plane_normal_hull);
            o.plane_normal_hull = (n + Vec3::z() * 5e-4).normalize().into();
        };
        let mut stray = obs.clone();
        tilt(&mut stray[0]);
        let m = measure(&pair_of(&stray), &cams, &att, &p);
        assert_eq!(m.status, measurement_status::INCONSISTENT_CAMERAS, "{}", text_of(&m.detail));
        assert!(text_of(&m.detail).contains("off the axis"), "{}", text_of(&m.detail));
        // ... while four cameras tell, and leave it out.
        let mut four_at = centres.to_vec();
        four_at.push(Vec3::new(10_000.0, -12_000.0, 0.0));
        let (cams4, mut obs4) = rig(&four_at, 2500.0);
        noisy(&mut obs4);
        tilt(&mut obs4[0]);
        let m = measure(&pair_of(&obs4), &cams4, &att, &p);
        assert_eq!(m.status, measurement_status::OK, "{}", text_of(&m.detail));
        assert_eq!(m.cameras.map(|q| q.used), [0, 1, 1, 1]);
        assert!(text_of(&m.cameras[0].detail).starts_with("left out: "), "{}", text_of(&m.cameras[0].detail));
        assert!((m.verticality_deg - 90.0).abs() < 1e-9);

        // Another diameter in one camera (a sleeve): left out the same way.
        let mut sleeve = obs.clone();
        sleeve[1].half_angle_rad *= 1.3;
        let m = measure(&pair_of(&sleeve), &cams, &att, &p);
        assert_eq!(m.status, measurement_status::OK, "{}", text_of(&m.detail));
        assert_eq!([m.cameras[0].used, m.cameras[1].used, m.cameras[2].used], [1, 0, 1]);

        // Two of three blinded: nothing to measure with, and the first camera at fault is named.
        blind[1].status = axis_status::POOR_FIT;
        let m = measure(&pair_of(&blind), &cams, &att, &p);
        assert_eq!((m.status, m.status_camera), (measurement_status::POOR_FIT, 1));
    }

    #[test]
    fn every_check_names_what_failed() {
        let p = SolveParams::default();
        let att = Interpolated::exact(Mat3::identity());
        let (cams, obs) = rig(&[Vec3::new(-30_000.0, 0.0, 0.0), Vec3::new(30_000.0, 0.0, 0.0)], 2500.0);
        let ok = measure(&pair_of(&obs), &cams, &att, &p);
        assert_eq!(ok.status, measurement_status::OK, "{}", text_of(&ok.detail));
        assert!((ok.verticality_deg - 90.0).abs() < 1e-9);
        assert!((ok.cameras[0].radius_mm - 2500.0).abs() < 1e-6 && (ok.cameras[1].radius_mm - 2500.0).abs() < 1e-6);

        // Cameras nearly in line: the planes meet at a tiny angle.
        let (c2, o2) = rig(&[Vec3::new(-500.0, 0.0, 0.0), Vec3::new(500.0, 0.0, 0.0)], 2500.0);
        let mut flat = measure(&pair_of(&o2), &c2, &att, &p);
        assert_eq!(flat.status, measurement_status::DEGENERATE_GEOMETRY);
        null_unless_ok(&mut flat);
        assert!(flat.verticality_deg.is_nan() && flat.sigma_deg.is_nan());

        let lost = measure(&Pair { obs: vec![Some(obs[0]), None], ..pair_of(&obs) }, &cams, &att, &p);
        assert_eq!((lost.status, lost.status_camera), (measurement_status::CAMERA_LOST, 1));
        assert!(lost.verticality_deg.is_nan());
        for (axis, status) in [
            (axis_status::PILE_NOT_FOUND, measurement_status::PILE_NOT_FOUND),
            (axis_status::POOR_FIT, measurement_status::POOR_FIT),
            (axis_status::BAD_FRAME, measurement_status::BAD_FRAME),
        ] {
            let mut bad = obs.clone();
            bad[0].status = axis;
            bad[0].detail = fixed_text("why");
            let m = measure(&pair_of(&bad), &cams, &att, &p);
            assert_eq!((m.status, m.status_camera, text_of(&m.detail).as_str()), (status, 0, "why"));
        }

        // One camera took a wider edge (a sleeve, a ring): 5% more radius.
        let mut wide = obs.clone();
        wide[1].half_angle_rad *= 1.05;
        let m = measure(&pair_of(&wide), &cams, &att, &p);
        assert_eq!(m.status, measurement_status::INCONSISTENT_CAMERAS, "{}", text_of(&m.detail));
        // Both agree, but not with the pile's known diameter.
        let m = measure(&pair_of(&obs), &cams, &att, &SolveParams { pile_diameter_mm: Some(5600.0), ..p });
        assert_eq!(m.status, measurement_status::INCONSISTENT_CAMERAS);
        let m = measure(&pair_of(&obs), &cams, &att, &SolveParams { pile_diameter_mm: Some(5010.0), ..p });
        assert_eq!(m.status, measurement_status::OK, "within the tolerance");
        // Every check passes, but σ is over the limit.
        let noisy = Interpolated { variance_factor: 1.0, ..att };
        let loose = SolveParams { attitude_sigma_rad: [0.1f64.to_radians(); 3], ..p };
        let m = measure(&pair_of(&obs), &cams, &noisy, &loose);
        assert_eq!(m.status, measurement_status::IMPRECISE, "{}", text_of(&m.detail));

        let none = Interpolated {
            global_from_hull: None,
            status: measurement_status::NO_ATTITUDE,
            trace: None,
            no_heading: false,
            variance_factor: f64::NAN,
            hull_rate_rad_s: None,
        };
        assert_eq!(measure(&pair_of(&obs), &cams, &none, &p).status, measurement_status::NO_ATTITUDE);
        let no_heading = Interpolated { no_heading: true, ..att };
        let m = measure(&pair_of(&obs), &cams, &no_heading, &p);
        assert_eq!((m.status, m.flags), (measurement_status::OK, measurement_flags::NO_HEADING));
    }

    #[test]
    fn an_edge_that_leans_off_the_axis_makes_the_cameras_inconsistent() {
        let (cams, mut obs) = rig(&[Vec3::new(-30_000.0, 0.0, 0.0), Vec3::new(30_000.0, 0.0, 0.0)], 2500.0);
        // Each camera's tangent planes, as its edge lines: vertical planes touching the pile,
        // the first tilted by `lean` about the ray to the pile (an edge that followed a wire).
        let set_edges = |obs: &mut [AxisObservation], lean_rad: f64| {
            for (o, cam) in obs.iter_mut().zip(&cams) {
                let n = Vec3::from(o.plane_normal_hull);
                let c = (Mat3::identity() - n * n.transpose()) * 1e-10;
                o.plane_normal_cov.copy_from_slice(c.transpose().as_slice());
                let ray = Vec3::z().cross(&n);
                for (k, sign) in [(0, 1.0), (1, -1.0)] {
                    let about_z = Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), sign * o.half_angle_rad);
                    let tilt = if k == 0 && o.camera == 1 { lean_rad } else { 0.0 };
                    let tilted = Rotation3::new(ray.normalize() * tilt);
                    let tangent = tilted * (about_z * n);
                    let k_inv_t = cam.intrinsics.k().transpose().try_inverse().unwrap();
                    let l = k_inv_t * (cam.cam_from_hull * tangent);
                    o.edge_lines[k] = [l.x, l.y, l.z];
                }
            }
        };
        let p = SolveParams::default();
        let att = Interpolated::exact(Mat3::identity());
        // σ of a tangent plane here: √2 · √(2·1e-10) = 2e-5 rad, 0.0011°.
        set_edges(&mut obs, 0.002f64.to_radians());
        let m = measure(&pair_of(&obs), &cams, &att, &p);
        assert_ne!(m.status, measurement_status::INCONSISTENT_CAMERAS, "{}", text_of(&m.detail));
        set_edges(&mut obs, 0.02f64.to_radians());
        let m = measure(&pair_of(&obs), &cams, &att, &p);
        assert_eq!(m.status, measurement_status::INCONSISTENT_CAMERAS);
        assert!(text_of(&m.detail).contains("camera 1's edges lean 0.020°"), "{}", text_of(&m.detail));
    }

    #[test]
    fn sigma_grows_with_the_attitude_noise_and_the_calibration() {
        let (mut cams, mut obs) = rig(&[Vec3::new(-30_000.0, 0.0, 0.0), Vec3::new(30_000.0, 0.0, 0.0)], 2500.0);
        for o in &mut obs {
            // 1e-5 rad of plane noise, isotropic in the plane's tangent space.
            let n = Vec3::from(o.plane_normal_hull);
            let c = (Mat3::identity() - n * n.transpose()) * 1e-10;
            o.plane_normal_cov.copy_from_slice(c.transpose().as_slice());
        }
        let att = Interpolated { variance_factor: 1.0, ..Interpolated::exact(Mat3::identity()) };
        let p = SolveParams::default();
        let vision = measure(&pair_of(&obs), &cams, &att, &p).sigma_deg;
        assert!(vision > 0.0);
        let noisy = SolveParams { attitude_sigma_rad: [0.01f64.to_radians(); 3], ..p };
        let with_attitude = measure(&pair_of(&obs), &cams, &att, &noisy).sigma_deg;
        // A vertical axis: the worst horizontal direction takes all of one angle's 0.01°.
        assert!((with_attitude.powi(2) - vision.powi(2) - 0.01f64.powi(2)).abs() < 1e-9, "{with_attitude}");
        // Averaging four samples quarters the noise's variance, not the bias's.
        let averaged = Interpolated { variance_factor: 0.25, ..att };
        let biased = SolveParams { attitude_bias_rad: [0.01f64.to_radians(); 3], ..noisy };
        let with_bias = measure(&pair_of(&obs), &cams, &averaged, &biased).sigma_deg;
        let expected = vision.powi(2) + 0.25 * 0.01f64.powi(2) + 0.01f64.powi(2);
        assert!((with_bias.powi(2) - expected).abs() < 1e-9, "{with_bias}");
        cams[0].rotation_sigma_rad = 0.005f64.to_radians();
        let with_calibration = measure(&pair_of(&obs), &cams, &att, &p).sigma_deg;
        assert!(with_calibration > vision + 0.001, "{with_calibration} vs {vision}");
    }

    #[test]
    fn a_pile_that_jumps_against_the_recent_ones_is_flagged() {
        let p = SolveParams::default();
        let mut h = PileHistory::new(15);
        let at = |r: f64| {
            let mut m = PileMeasurement { axis_point_hull_mm: [0.0, 30_000.0, 0.0], ..PileMeasurement::default() };
            for q in &mut m.cameras[..2] {
                q.radius_mm = r;
                q.used = 1;
            }
            m
        };
        for i in 0..10 {
            let mut m = at(2500.0 + i as f64);
            h.check(&mut m, 800.0, &p);
            assert_eq!(m.status, measurement_status::OK);
        }
        let mut jump = at(2700.0);
        h.check(&mut jump, 800.0, &p);
        assert_eq!(jump.status, measurement_status::INCONSISTENT_FRAMES, "{}", text_of(&jump.detail));
        let mut back = at(2503.0);
        h.check(&mut back, 800.0, &p);
        assert_eq!(back.status, measurement_status::OK);
        // The same radius, but the axis a metre and a half away.
        let mut moved = at(2503.0);
        moved.axis_point_hull_mm = [1500.0, 30_000.0, 0.0];
        h.check(&mut moved, 800.0, &p);
        assert_eq!(moved.status, measurement_status::INCONSISTENT_FRAMES, "{}", text_of(&moved.detail));
    }

    #[test]
    fn lossless_pairing_waits_for_a_slow_camera_however_long() {
        let obs = |cam: u32, t: i64| AxisObservation { camera: cam, exposure_ns: t, ..AxisObservation::default() };
        let mut p = Pairing::new(2, 10, i64::MAX);
        for t in 0..50 {
            p.add(obs(0, t * 100), 0);
        }
        assert!(p.ready(i64::MAX / 2).is_empty(), "camera 1 is slow, not lost");
        p.add(obs(1, 0), 0);
        p.add(obs(1, 100), 0);
        let r = p.ready(i64::MAX / 2);
        assert_eq!(r.len(), 2);
        assert!(r.iter().all(|q| q.complete()));
    }

    #[test]
    fn pairs_by_exposure_and_gives_up_on_a_lost_camera() {
        let mut p = Pairing::new(2, 10, 300);
        let obs = |cam: u32, t: i64| AxisObservation { camera: cam, exposure_ns: t, ..AxisObservation::default() };
        p.add(obs(0, 100), 0);
        p.add(obs(1, 105), 0);
        p.add(obs(0, 200), 0);
        let r = p.ready(0);
        assert_eq!(r.len(), 1);
        assert!(r[0].complete());
        p.add(obs(0, 600), 0);
        let r = p.ready(0);
        assert_eq!(r.len(), 1, "the pair at 200 is given up when camera 0 is 400 ns ahead");
        assert!(r[0].obs[1].is_none());
        // A complete pair waits behind an older incomplete one, until that one's missing
        // camera delivers a later frame: measurements leave in time order.
        let mut q = Pairing::new(2, 10, 1_000);
        q.add(obs(0, 100), 0);
        q.add(obs(0, 200), 0);
        assert!(q.ready(0).is_empty(), "camera 1 may still deliver 100");
        q.add(obs(1, 200), 0);
        let r = q.ready(0);
        assert_eq!(r.iter().map(|p| p.exposure_ns).collect::<Vec<_>>(), vec![100, 200]);
        assert!(r[0].obs[1].is_none() && r[1].complete());
        p.done(200);
        // The right camera's observation of 200 comes too late: dropped, not a second pair.
        p.add(obs(1, 205), 0);
        assert_eq!(p.late, 1);
        let r = p.ready(10_000);
        assert_eq!(r.iter().map(|p| p.exposure_ns).collect::<Vec<_>>(), vec![600], "only the pair at 600 remains");
    }
}
