//! Axis extraction node, one per camera: reads each frame in place from
//! `plumb/<camera>/frames`, finds the pile's silhouette edges and publishes the axis plane on
//! `plumb/<camera>/axis`.
//!
//! When frames arrive faster than they are processed, the newest is taken and the skipped ones
//! are counted; an extractor never works through a backlog.

use anyhow::{anyhow, Context, Result};
use iceoryx2::prelude::*;
use plumb_runtime::clock::mono_ns;
use plumb_runtime::contract::{rig_camera, NodeContext, NodeContract, Port, Ports};
use plumb_runtime::viz::{rerun, Viz};
use plumb_runtime::{ports, Flow, NodeSpec, PipelineConfig};
use plumb_shm_types::{axis_status, fixed_text, frame_flags, names, pixel_format, AxisObservation, FrameHeader, Stage};
use plumb_vision::{AxisFit, EdgeParams, ExtractError, ExtractParams, Extractor, ImageView, Layout, Roi};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// Every how many rows an edge is located; default: `EdgeParams::row_step_for` the
    /// camera's height (4 from 3000 rows, else 2).
    #[serde(default)]
    row_step: Option<usize>,
    #[serde(default = "default_min_contrast")]
    min_contrast: f32,
    #[serde(default = "default_min_points")]
    min_points: usize,
    /// Track the pile between frames (a full search on start-up and on loss).
    #[serde(default = "default_true")]
    track: bool,
    /// The operator's region of interest `[u0, v0, u1, v1]`, pixels.
    #[serde(default)]
    roi: Option<[usize; 4]>,
    /// The camera's tone curve exponent (its `Gamma` feature; about 2.2 for sRGB output), over
    /// the rig's `gamma` for the camera (absent in both: 1, linear). The edge fit models it.
    #[serde(default)]
    gamma: Option<f32>,
    /// How much a colour frame's hue counts against its luma in locating and weighing edges
    /// (`EdgeParams::chroma_weight`; 1 takes the plain colour difference) ...
    #[serde(default = "default_chroma_weight")]
    chroma_weight: f32,
    /// ... and in a frame whose source flagged its chroma `CHROMA_SUBSAMPLED` (a 4:2:0 JPEG file,
    /// a video stream): `EdgeParams::subsampled_chroma_weight`.
    #[serde(default = "default_subsampled_chroma_weight")]
    subsampled_chroma_weight: f32,
    /// Tell an unflagged RGB stream's coarse hue from its first frames' pixels (a frame that went
    /// through 4:2:0 JPEG and came as PNG or raw RGB), and weigh it as if flagged.
    #[serde(default = "default_true")]
    coarse_hue_from_pixels: bool,
    /// Refine each edge point by the fit of a blurred step to its profile through the tone
    /// curve (true), or keep the area method's position (false). Absent: on when the camera's
    /// tone curve is not linear (`EdgeParams::profile_fit_for`).
    #[serde(default)]
    profile_fit: Option<bool>,
}

fn default_chroma_weight() -> f32 {
    EdgeParams::default().chroma_weight
}

fn default_subsampled_chroma_weight() -> f32 {
    EdgeParams::default().subsampled_chroma_weight
}

fn default_true() -> bool {
    true
}

fn default_min_contrast() -> f32 {
    8.0
}
fn default_min_points() -> usize {
    50
}

/// The layout of a frame's pixels, or why the frame header cannot be read as the rig's camera.
pub fn check_header(h: &FrameHeader, len: usize, width: u32, height: u32) -> Result<Layout, String> {
    if h.flags & frame_flags::SOURCE_ERROR != 0 {
        return Err("the source marked the frame bad".into());
    }
    let layout = match h.pixel_format {
        pixel_format::GRAY8 => Layout::Gray,
        pixel_format::RGB8 => Layout::Rgb,
        pixel_format::BAYER_RG8 => Layout::Bayer([0, 1, 1, 2]),
        pixel_format::BAYER_BG8 => Layout::Bayer([2, 1, 1, 0]),
        pixel_format::BAYER_GR8 => Layout::Bayer([1, 0, 2, 1]),
        pixel_format::BAYER_GB8 => Layout::Bayer([1, 2, 0, 1]),
        other => return Err(format!("pixel format {other} is not one plumb reads")),
    };
    if (h.width, h.height) != (width, height) {
        return Err(format!("frame is {}×{}, the rig says {width}×{height}", h.width, h.height));
    }
    let row = h.width as usize * layout.bytes_per_pixel();
    let need = (h.stride as usize).saturating_mul(h.height.saturating_sub(1) as usize) + row;
    if (h.stride as usize) < row || len < need {
        return Err(format!("payload of {len} bytes is too short for {}×{} at stride {}", h.width, h.height, h.stride));
    }
    Ok(layout)
}

impl Params {
    /// The checked parameters' region of interest.
    fn check(&self) -> Result<Option<Roi>, String> {
        if self.min_points < 8
            || self.row_step == Some(0)
            || !(self.min_contrast.is_finite() && self.min_contrast > 0.0)
        {
            return Err("min_points must be ≥ 8, row_step ≥ 1 and min_contrast > 0".into());
        }
        if let Some(g) = self.gamma.filter(|g| !(g.is_finite() && (0.2..=5.0).contains(g))) {
            return Err(format!("gamma must be in [0.2, 5], got {g}"));
        }
        for (key, w) in
            [("chroma_weight", self.chroma_weight), ("subsampled_chroma_weight", self.subsampled_chroma_weight)]
        {
            if !(w.is_finite() && (0.05..=1.0).contains(&w)) {
                return Err(format!("{key} must be in [0.05, 1], got {w}"));
            }
        }
        match self.roi {
            Some([u0, v0, u1, v1]) if u1 > u0 && v1 > v0 => Ok(Some(Roi { u0, v0, u1, v1 })),
            Some(r) => Err(format!("roi {r:?} must be [u0, v0, u1, v1] with u1 > u0 and v1 > v0")),
            None => Ok(None),
        }
    }
}

/// An observation's fields from a fit of its frame, status ok: what fusion reads of an axis
/// (the node and `plumb eval` fill it the same way).
pub fn observed(obs: &mut AxisObservation, fit: &AxisFit) {
    obs.status = axis_status::OK;
    obs.plane_normal_hull = fit.normal_hull.into();
    obs.plane_normal_cov.copy_from_slice(fit.normal_cov.transpose().as_slice());
    for (dst, l) in obs.edge_lines.iter_mut().zip(fit.edge_lines.iter()) {
        *dst = [l.a, l.b, l.c];
    }
    for (dst, [a, b]) in obs.edge_ends.iter_mut().zip(fit.edge_ends) {
        *dst = [a.0, a.1, b.0, b.1];
    }
    obs.edge_bows = fit.edge_bows;
    obs.inliers = fit.inliers as u32;
    obs.candidates = fit.candidates as u32;
    obs.residual_rms_px = fit.residual_rms_px;
    obs.edge_contrast = fit.contrast;
    obs.half_angle_rad = fit.half_angle_rad;
    obs.coverage = fit.coverage;
}

/// An observation's status and detail when its frame gave no axis.
pub fn not_observed(obs: &mut AxisObservation, e: &ExtractError) {
    obs.status = if e.is_not_found() { axis_status::PILE_NOT_FOUND } else { axis_status::POOR_FIT };
    obs.detail = fixed_text(&e.to_string());
}

/// `kind = "axis"`: one camera's axis plane from its frames.
#[derive(Debug)]
pub struct Axis;

impl NodeContract for Axis {
    fn kind(&self) -> &'static str {
        "axis"
    }

    fn check(&self, cfg: &PipelineConfig, spec: &NodeSpec) -> Result<Ports, String> {
        let camera = rig_camera(cfg, spec)?;
        let params: Params = spec.params()?;
        params.check()?;
        Ok(Ports {
            inputs: vec![Port::of::<FrameHeader>(names::frames(camera))],
            outputs: vec![Port::of::<AxisObservation>(names::axis(camera))],
        })
    }

    fn run(&self, ctx: NodeContext<'_>) -> Result<()> {
        run(ctx.cfg, ctx.spec, ctx.viz)
    }
}

pub fn run(cfg: &PipelineConfig, spec: &NodeSpec, viz: &Viz) -> Result<()> {
    let params: Params = spec.params().map_err(|e| anyhow!(e))?;
    let camera = spec.camera.as_deref().context("axis node without camera")?;
    let (index, cam) = cfg.rig.camera(camera).with_context(|| format!("camera {camera} not in the rig"))?;
    let cam = *cam;
    let roi = params.check().map_err(|e| anyhow!(e))?;
    let gamma = params.gamma.unwrap_or_else(|| cfg.rig.gamma(camera));
    let mut extractor = Extractor::new(ExtractParams {
        edges: EdgeParams {
            row_step: params.row_step.unwrap_or_else(|| EdgeParams::row_step_for(cam.intrinsics.height)).max(1),
            min_contrast: params.min_contrast,
            gamma,
            chroma_weight: params.chroma_weight,
            subsampled_chroma_weight: params.subsampled_chroma_weight,
            profile_fit: params.profile_fit.unwrap_or_else(|| EdgeParams::profile_fit_for(gamma)),
            ..EdgeParams::default()
        },
        min_points: params.min_points,
        detect_coarse_hue: params.coarse_hue_from_pixels,
        track: params.track,
        roi,
        ..ExtractParams::default()
    });
    let node = ports::create_node::<ipc::Service>(cfg, &spec.name)?;
    let inlet = ports::frames_inlet(&node, &names::frames(camera), &cfg.qos)?;
    let outlet = ports::message_outlet::<ipc::Service, AxisObservation>(&node, &names::axis(camera), &cfg.qos)?;
    // Lossless runs lose nothing at start either: wait for the reader downstream.
    if cfg.qos.lossless && !outlet.wait_for_readers(&node, 1, std::time::Duration::from_secs(30))? {
        return Ok(());
    }
    tracing::info!(node = %spec.name, "extracting the axis of camera {camera} from {}", inlet.name());

    let (mut processed, mut skipped, mut failed) = (0u64, 0u64, 0u64);
    let lossless = cfg.qos.lossless;
    let step = || -> Result<Flow> {
        inlet.drain_events();
        loop {
            // Live: the newest waiting frame, the older ones counted as skipped.
            // Lossless (replay): every frame, in order.
            let mut next = None;
            loop {
                match inlet.subscriber.receive() {
                    Ok(Some(s)) => {
                        if next.replace(s).is_some() {
                            skipped += 1;
                        }
                        if lossless {
                            break;
                        }
                    }
                    Ok(None) => break,
                    Err(e) => return Err(anyhow!("{}: receive: {e:?}", inlet.name())),
                }
            }
            let Some(frame) = next else { return Ok(Flow::Continue) };
            let start = mono_ns();
            let header = *frame.user_header();
            let mut obs = AxisObservation {
                seq: header.seq,
                exposure_ns: header.exposure_ns,
                camera: index as u32,
                trace: header.trace,
                ..AxisObservation::default()
            };
            if header.flags & frame_flags::END_OF_STREAM != 0 {
                obs.status = axis_status::END_OF_STREAM;
                tracing::info!(node = %spec.name, "end of stream after {processed} frames");
            } else {
                match check_header(&header, frame.payload().len(), cam.intrinsics.width, cam.intrinsics.height) {
                    Err(why) => {
                        tracing::warn!(node = %spec.name, seq = header.seq, "bad frame: {why}");
                        obs.status = axis_status::BAD_FRAME;
                        obs.detail = fixed_text(&why);
                    }
                    Ok(layout) => {
                        let view = ImageView::new(
                            frame.payload(),
                            header.width as usize,
                            header.height as usize,
                            header.stride as usize,
                            layout,
                        )
                        .map(|v| v.with_subsampled_chroma(header.flags & frame_flags::CHROMA_SUBSAMPLED != 0));
                        let told = extractor.hue_verdict().is_some();
                        let result = view.map(|v| extractor.extract(&v, &cam));
                        if let (false, Some(v)) = (told, extractor.hue_verdict()) {
                            let word = if v.coarse { "coarse, weighed as subsampled" } else { "full" };
                            tracing::info!(
                                node = %spec.name,
                                "hue {word} (the pixels' hue spread {:.2} px² over {} sharp edges of {})",
                                v.median_px2,
                                v.edges,
                                v.seen
                            );
                        }
                        match result {
                            Some(Ok(fit)) => {
                                if viz.enabled() && viz.has_room() {
                                    log_fit(viz, &extractor, &fit, &cam, &header, (mono_ns() - start, skipped));
                                }
                                observed(&mut obs, &fit);
                            }
                            Some(Err(e)) => {
                                failed += 1;
                                not_observed(&mut obs, &e);
                                if failed.is_power_of_two() {
                                    tracing::warn!(node = %spec.name, seq = header.seq, "no axis ({failed} frames so far): {e}");
                                }
                            }
                            None => {
                                obs.status = axis_status::BAD_FRAME;
                                obs.detail = fixed_text("the payload does not hold the frame");
                            }
                        }
                    }
                }
                processed += 1;
            }
            // Release the frame before publishing: the camera can reuse its memory sooner.
            drop(frame);
            if obs.status != axis_status::OK && obs.status != axis_status::END_OF_STREAM && viz.enabled() {
                let (node, lines) = (viz.node().to_string(), format!("{}/image/lines", viz.camera_entity()));
                viz.log_at(header.seq, header.exposure_ns, move |rec| {
                    rec.log(format!("drops/{node}/no_axis"), &rerun::Scalars::single(failed as f64))?;
                    rec.log(lines, &rerun::Clear::recursive())
                });
            }
            obs.trace.push(Stage::Axis, index as u8, start, mono_ns());
            outlet.send(obs)?;
        }
    };
    let result = plumb_runtime::serve(&[&inlet.listener], None, step);
    tracing::info!(node = %spec.name, "stopped: {processed} frames processed, {skipped} skipped, {failed} without axis");
    result
}

/// Logs what the extractor saw and fitted, in the coordinates of the logged (decimated) image:
/// a sample of the edge points, both edge lines and the axis's image between them (straight in
/// the undistorted image, so drawn as curves through the lens), and the fit's quality.
fn log_fit(
    viz: &Viz,
    extractor: &Extractor,
    fit: &plumb_vision::AxisFit,
    cam: &plumb_model::camera::CameraModel,
    header: &FrameHeader,
    (busy_ns, skipped): (i64, u64),
) {
    let scale = f64::from(viz.settings.image_scale.max(1));
    let k = cam.intrinsics;
    let per_edge = viz.settings.edge_points.max(1);
    let points: Vec<[f32; 2]> = extractor
        .edge_points()
        .iter()
        .flat_map(|side| {
            let step = side.len().div_ceil(per_edge).max(1);
            side.iter().step_by(step).map(|e| [(e.u / scale) as f32, (e.v / scale) as f32])
        })
        .collect();
    // Points of an undistorted line, 25 along the frame's long way across it: down the rows,
    // or along the columns for a camera on its side (its pile lies across the frame).
    let [l, r] = fit.edge_lines;
    let extent = f64::from(if l.runs_down() { k.height } else { k.width });
    let nan = (f64::NAN, f64::NAN);
    let strip = |f: &dyn Fn(f64) -> (f64, f64)| -> Vec<[f32; 2]> {
        (0..=24)
            .map(|i| f(extent * f64::from(i) / 24.0))
            .map(|(u, v)| k.distort_pixel(u, v))
            .filter(|(u, v)| u.is_finite() && v.is_finite())
            .map(|(u, v)| [(u / scale) as f32, (v / scale) as f32])
            .collect()
    };
    let mid = |t: f64| match (l.point_at(t), r.point_at(t)) {
        (Some(a), Some(b)) => (0.5 * (a.0 + b.0), 0.5 * (a.1 + b.1)),
        _ => nan,
    };
    let strips = vec![strip(&|t| l.point_at(t).unwrap_or(nan)), strip(&|t| r.point_at(t).unwrap_or(nan)), strip(&mid)];
    let (image, node, camera) = (viz.camera_entity() + "/image", viz.node().to_string(), viz.camera_entity());
    let (rms, inliers, contrast) = (fit.residual_rms_px, fit.inliers as f64, fit.contrast);
    let camera_name = camera.rsplit('/').next().unwrap_or("camera").to_string();
    viz.log_at(header.seq, header.exposure_ns, move |rec| {
        rec.log(
            format!("{image}/edges"),
            &rerun::Points2D::new(points).with_radii([1.0]).with_colors([[255, 200, 0]]),
        )?;
        rec.log(
            format!("{image}/lines"),
            &rerun::LineStrips2D::new(strips).with_colors([[0, 200, 255], [0, 200, 255], [255, 60, 60]]).with_labels([
                "left edge",
                "right edge",
                "axis",
            ]),
        )?;
        rec.log(format!("quality/{camera_name}/residual_px"), &rerun::Scalars::single(rms))?;
        rec.log(format!("quality/{camera_name}/inliers"), &rerun::Scalars::single(inliers))?;
        rec.log(format!("quality/{camera_name}/contrast"), &rerun::Scalars::single(contrast))?;
        rec.log(format!("drops/{node}/skipped_frames"), &rerun::Scalars::single(skipped as f64))?;
        rec.log(format!("latency/{node}_ms"), &rerun::Scalars::single(busy_ns as f64 / 1e6))
    });
}
