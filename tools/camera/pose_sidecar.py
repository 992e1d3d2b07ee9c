#!/usr/bin/env python3
"""veer's camera sidecar: a person's pose from RGB images, as skeleton-json lines.

Runs MediaPipe Pose (BlazePose, the `pose_landmark_full.tflite` model that the PyPI wheel
`mediapipe==0.10.21` ships; Apache-2.0) on a webcam, a video file, an image file or a folder
of images, and writes one skeleton-json line per frame with a person (see README.md, "The
person in the cell") to standard output or as UDP datagrams:

    tools/camera/pose_sidecar.py 0 | veer perceive --source skeleton-json --stdin
    tools/camera/pose_sidecar.py video.mp4 --udp 127.0.0.1:7400
    veer perceive --source camera --camera 0          # veer starts this script itself

The joints are MediaPipe's world landmarks (metres, origin between the hips) turned y up:
MediaPipe's x (image right), y (down), z (away from the camera) become (x, -y, -z), so a
person facing the camera has their left at +x and faces +z, the convention of the BVH
captures and of veer's default placement. Confidence is the landmark's visibility.

`--image-landmarks FILE` also writes each frame's image landmarks (pixels) as JSON lines,
for checking the pose against an image by hand.
"""

import argparse
import json
import pathlib
import socket
import sys
import time

# veer joint name -> BlazePose landmark index (human/src/names.rs, MEDIAPIPE_INDEX).
LANDMARKS = {
    "head": 0,
    "left_shoulder": 11,
    "right_shoulder": 12,
    "left_elbow": 13,
    "right_elbow": 14,
    "left_wrist": 15,
    "right_wrist": 16,
    "left_hip": 23,
    "right_hip": 24,
    "left_knee": 25,
    "right_knee": 26,
    "left_ankle": 27,
    "right_ankle": 28,
}
IMAGE_SUFFIXES = {".png", ".jpg", ".jpeg", ".bmp"}


def frames(source, cv2):
    """(image in BGR, time in s, name) for every frame of the source."""
    path = pathlib.Path(source)
    if source.isdigit() or source.startswith("/dev/video"):
        cap = cv2.VideoCapture(int(source) if source.isdigit() else source)
        if not cap.isOpened():
            raise SystemExit(f"pose_sidecar: cannot open camera {source}")
        t0 = time.monotonic()
        while True:
            ok, img = cap.read()
            if not ok:
                raise SystemExit(f"pose_sidecar: camera {source} stopped delivering frames")
            yield img, time.monotonic() - t0, f"camera {source}"
    elif path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        if not files:
            raise SystemExit(f"pose_sidecar: no images ({', '.join(sorted(IMAGE_SUFFIXES))}) in {path}")
        for k, f in enumerate(files):
            img = cv2.imread(str(f))
            if img is None:
                print(f"pose_sidecar: cannot read {f}, skipped", file=sys.stderr)
                continue
            yield img, k / 30.0, f.name
    elif path.suffix.lower() in IMAGE_SUFFIXES:
        img = cv2.imread(str(path))
        if img is None:
            raise SystemExit(f"pose_sidecar: cannot read image {path}")
        yield img, 0.0, path.name
    else:
        if not path.exists():
            raise SystemExit(f"pose_sidecar: no such file or camera: {source}")
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise SystemExit(f"pose_sidecar: cannot open video {path}")
        fps = cap.get(cv2.CAP_PROP_FPS) or 30.0
        k = 0
        while True:
            ok, img = cap.read()
            if not ok:
                return
            yield img, k / fps, f"{path.name}#{k}"
            k += 1


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("source", help="webcam index (0) or /dev/videoN, a video file, an image, or a folder of images")
    ap.add_argument("--udp", metavar="HOST:PORT", help="send datagrams here (default: lines on standard output)")
    ap.add_argument("--person", type=int, default=0, help="person id of the lines (default 0)")
    ap.add_argument("--max-frames", type=int, help="stop after this many frames")
    ap.add_argument("--image-landmarks", metavar="FILE", help="also write image landmarks (pixels) here")
    args = ap.parse_args()

    import cv2
    import mediapipe as mp

    sock, addr = None, None
    if args.udp:
        host, _, port = args.udp.rpartition(":")
        sock, addr = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), (host, int(port))
    still = pathlib.Path(args.source).is_dir() or pathlib.Path(args.source).suffix.lower() in IMAGE_SUFFIXES
    debug = open(args.image_landmarks, "w") if args.image_landmarks else None
    pose = mp.solutions.pose.Pose(static_image_mode=still, model_complexity=1, min_detection_confidence=0.5)
    n = 0
    for img, t, name in frames(args.source, cv2):
        started = time.monotonic()
        result = pose.process(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        ms = 1000 * (time.monotonic() - started)
        if not result.pose_world_landmarks:
            print(f"pose_sidecar: {name}: no person ({ms:.0f} ms)", file=sys.stderr)
        else:
            world = result.pose_world_landmarks.landmark
            joints = {
                j: [world[i].x, -world[i].y, -world[i].z, min(1.0, max(0.0, world[i].visibility))]
                for j, i in LANDMARKS.items()
            }
            line = json.dumps({"stamp_s": t, "person": args.person, "source": "mediapipe", "joints": joints})
            if sock:
                sock.sendto(line.encode(), addr)
            else:
                print(line, flush=True)
            if debug:
                h, w = img.shape[:2]
                px = {j: [result.pose_landmarks.landmark[i].x * w, result.pose_landmarks.landmark[i].y * h] for j, i in LANDMARKS.items()}
                debug.write(json.dumps({"frame": name, "ms": ms, "pixels": px}) + "\n")
                debug.flush()
            print(f"pose_sidecar: {name}: person, {ms:.0f} ms", file=sys.stderr)
        n += 1
        if args.max_frames and n >= args.max_frames:
            break
    return 0


if __name__ == "__main__":
    sys.exit(main())
