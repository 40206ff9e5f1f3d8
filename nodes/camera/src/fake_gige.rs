//! A GigE Vision camera in this process that serves given Mono8 frames: Aravis's own fake camera
//! (`ArvGvFakeCamera`, the real GVCP and GVSP on an interface's address) with a fill callback
//! that copies the frames in turn. `plumb sim gige` serves a dataset's frames through it, so a
//! pile is measured through GigE Vision end to end.
//!
//! The one place in plumb with `unsafe`: the safe `aravis` crate does not wrap
//! `arv_fake_camera_set_fill_pattern`, so it is called through `aravis-sys`.
#![allow(unsafe_code)]

use anyhow::{bail, Context, Result};
use aravis::glib::object::ObjectType;
use aravis_sys as ffi;
use std::ffi::c_void;

/// The frames served, in turn: each `width × height` bytes.
struct Frames {
    frames: Vec<Vec<u8>>,
    len: usize,
}

/// Aravis calls this on the fake camera's one thread (which also answers GVCP) for each frame it
/// sends, after it has filled in the buffer's size and pixel format: it must be quick and must
/// not unwind into C.
unsafe extern "C" fn fill(
    buffer: *mut ffi::ArvBuffer,
    data: *mut c_void,
    _exposure_us: u32,
    _gain: u32,
    pixel_format: ffi::ArvPixelFormat,
) {
    // SAFETY: `data` is the `Frames` that `FakeGige` owns; Aravis stops calling this before the
    // callback is cleared in `Drop`, and `Frames` is only read.
    let frames = unsafe { &*(data as *const Frames) };
    if buffer.is_null() || pixel_format != ffi::ARV_PIXEL_FORMAT_MONO_8 {
        return;
    }
    // SAFETY: `buffer` is the live buffer Aravis is filling; its image size is set before this call.
    let (w, h, id) = unsafe {
        (
            ffi::arv_buffer_get_image_width(buffer),
            ffi::arv_buffer_get_image_height(buffer),
            ffi::arv_buffer_get_frame_id(buffer),
        )
    };
    let n = usize::try_from(w).unwrap_or(0) * usize::try_from(h).unwrap_or(0);
    let Some(src) = frames.frames.get(id as usize % frames.frames.len().max(1)) else { return };
    if n != frames.len || src.len() != n {
        return;
    }
    // The size it reports is the bytes received (0 for a buffer being filled), not its capacity,
    // which is the payload: width × height for Mono8.
    // SAFETY: the buffer's data holds the payload of `w × h` Mono8 pixels, checked above.
    unsafe {
        let dst = ffi::arv_buffer_get_data(buffer, std::ptr::null_mut());
        if !dst.is_null() {
            std::ptr::copy_nonoverlapping(src.as_ptr(), dst, n);
        }
    }
}

/// A fake GigE Vision camera serving frames until it is dropped.
pub struct FakeGige {
    camera: aravis::FakeCamera,
    _gv: aravis::GvFakeCamera,
    frames: *mut Frames,
}

impl FakeGige {
    /// Serves `frames` (Mono8, `width × height` each) at `fps` on `address` (an address of one of
    /// this host's interfaces, e.g. 127.0.0.1), as the camera with `serial`.
    pub fn start(
        address: &str,
        serial: &str,
        (width, height): (u32, u32),
        fps: f64,
        frames: Vec<Vec<u8>>,
    ) -> Result<Self> {
        let len = width as usize * height as usize;
        if frames.is_empty() || frames.iter().any(|f| f.len() != len) {
            bail!("the fake camera needs frames of {width}×{height} bytes");
        }
        if !(fps.is_finite() && fps > 0.0) {
            bail!("frame rate {fps}: must be > 0");
        }
        let ip: std::net::Ipv4Addr = address.parse().with_context(|| format!("{address:?} is not an IPv4 address"))?;
        if crate::gige::answers(ip, std::time::Duration::from_millis(300)).unwrap_or(false) {
            bail!("a GigE Vision camera already answers at {address}");
        }
        let gv = aravis::GvFakeCamera::new(Some(address), Some(serial));
        if !gv.is_running() {
            bail!("{address} is not the address of an interface of this host");
        }
        let camera = gv.fake_camera().context("Aravis made no fake camera")?;
        for (register, value) in [
            (ffi::ARV_FAKE_CAMERA_REGISTER_WIDTH, width),
            (ffi::ARV_FAKE_CAMERA_REGISTER_HEIGHT, height),
            (ffi::ARV_FAKE_CAMERA_REGISTER_ACQUISITION_FRAME_PERIOD_US, (1e6 / fps).round() as u32),
        ] {
            if !camera.write_register(register as u32, value) {
                bail!("the fake camera refused register 0x{register:x} = {value}");
            }
        }
        let frames = Box::into_raw(Box::new(Frames { frames, len }));
        // SAFETY: `camera` is a live ArvFakeCamera; `frames` stays allocated until `Drop` has
        // cleared the callback (which takes the lock that each call of it holds).
        unsafe { ffi::arv_fake_camera_set_fill_pattern(camera.as_ptr(), Some(fill), frames.cast()) };
        Ok(Self { camera, _gv: gv, frames })
    }
}

impl Drop for FakeGige {
    fn drop(&mut self) {
        // SAFETY: after this call returns no fill callback runs (Aravis takes the fill pattern's
        // mutex both here and around each call), so the frames can be freed.
        unsafe {
            ffi::arv_fake_camera_set_fill_pattern(self.camera.as_ptr(), None, std::ptr::null_mut());
            drop(Box::from_raw(self.frames));
        }
    }
}
