#!/usr/bin/python3
"""An RTSP server on 127.0.0.1 (gst-rtsp-server) that streams image sequences as lossless H.264,
for trying `source = "rtsp"` without an IP camera, and for tests/video.rs.

    tools/rtsp-serve.py [--port 8554] [--fps 10] /left=DS/frames/left_%06d.png /right=DS/frames/right_%06d.png

Each MOUNT=PATTERN serves the PNG files PATTERN (a printf pattern from 0), looped, at
rtsp://127.0.0.1:PORT/MOUNT. Only interleaved RTP over the RTSP connection (TCP) is offered: no
UDP port is opened and nothing is multicast. Once listening it prints one line,
`READY rtsp://127.0.0.1:PORT`, and serves until it is killed.

Debian: python3-gi gir1.2-gst-rtsp-server-1.0 gstreamer1.0-plugins-good gstreamer1.0-plugins-ugly
(tools/setup.sh installs them). Run it with Debian's /usr/bin/python3, which has `gi`.
"""
import argparse
import os
import sys

import gi

gi.require_version("Gst", "1.0")
gi.require_version("GstRtsp", "1.0")
gi.require_version("GstRtspServer", "1.0")
from gi.repository import GLib, Gst, GstRtsp, GstRtspServer  # noqa: E402


def launch(pattern, fps):
    # Full-range I420 (colorimetry 1:4:0:0): with the default limited range, FFmpeg stretches the
    # levels back and a grey frame comes out up to 16 levels off. quantizer=0 is lossless.
    return (
        f'( multifilesrc location="{pattern}" index=0 loop=true caps="image/png,framerate={fps}/1" '
        "! pngdec ! videoconvert ! video/x-raw,format=I420,colorimetry=1:4:0:0 "
        "! x264enc pass=quant quantizer=0 speed-preset=ultrafast tune=zerolatency "
        f"key-int-max={fps} bframes=0 threads=1 ! rtph264pay name=pay0 pt=96 config-interval=-1 )"
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--port", type=int, default=8554, help="TCP port (0: any free one)")
    ap.add_argument("--fps", type=int, default=10)
    ap.add_argument("mounts", nargs="+", metavar="MOUNT=PATTERN")
    args = ap.parse_args()
    Gst.init(None)
    server = GstRtspServer.RTSPServer()
    server.set_address("127.0.0.1")
    server.set_service(str(args.port))
    for m in args.mounts:
        mount, sep, pattern = m.partition("=")
        if not sep or not mount.startswith("/"):
            sys.exit(f"rtsp-serve: {m!r}: expected /MOUNT=PATTERN")
        factory = GstRtspServer.RTSPMediaFactory()
        factory.set_launch(launch(os.path.abspath(pattern), args.fps))
        # Each client gets its own pipeline, from the first frame.
        factory.set_shared(False)
        factory.set_protocols(GstRtsp.RTSPLowerTrans.TCP)
        server.get_mount_points().add_factory(mount, factory)
    if server.attach(None) == 0:
        sys.exit(f"rtsp-serve: cannot listen on 127.0.0.1:{args.port}")
    print(f"READY rtsp://127.0.0.1:{server.get_bound_port()}", flush=True)
    GLib.MainLoop().run()


if __name__ == "__main__":
    main()
