"""Helpers for the capture tests: small synthetic recordings and a Kinect calibration.

The synthetic video shows a bright square that moves, stops, and moves again, so motion and
stops are known exactly; the WAV beside it has tone bursts at known times, so alignment can be
measured to the sample.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

FPS = 30.0
SIZE = (160, 96)  # width, height (even, as H.264 wants)


def square_frame(index: int, size: tuple[int, int] = SIZE) -> np.ndarray:
    """Frame `index`: a grey background with a white square whose x encodes the index."""
    w, h = size
    frame = np.full((h, w, 3), 60, np.uint8)
    x = 20 + (index * 3) % (w - 40)
    frame[30:50, x : x + 20] = 255
    frame[0:16, 0:16] = (4 * index) % 256  # a marker that survives lossy coding: index * 4
    return frame


def write_video(path: Path, n_frames: int, size: tuple[int, int] = SIZE, fps: float = FPS) -> Path:
    """An MJPG AVI of `square_frame`s (OpenCV writes it without any external codec)."""
    import cv2

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    assert writer.isOpened(), "OpenCV cannot write MJPG"
    for i in range(n_frames):
        writer.write(square_frame(i, size))
    writer.release()
    return path


def tone_bursts(duration_s: float, rate: int, bursts: list[tuple[float, float]]) -> np.ndarray:
    """Silence with a 440 Hz tone in each (start, end) second interval."""
    t = np.arange(int(duration_s * rate)) / rate
    x = np.zeros_like(t, dtype=np.float32)
    for a, b in bursts:
        on = (t >= a) & (t < b)
        x[on] = 0.5 * np.sin(2 * np.pi * 440 * t[on])
    return x.astype(np.float32)


def kinect_calibration_json(distorted: bool = True) -> str:
    """A raw Azure Kinect calibration (the JSON a device stores), with made-up but plausible
    values: depth camera at the origin, colour camera 32 mm to the side and tilted by 0.1 rad."""

    def camera(location, purpose, params, width, height, rotation, translation, radius):
        return {
            "Intrinsics": {"ModelParameterCount": 14, "ModelParameters": params,
                           "ModelType": "CALIBRATION_LensDistortionModelBrownConrady"},
            "Location": location, "Purpose": purpose, "MetricRadius": radius,
            "Rt": {"Rotation": rotation, "Translation": translation},
            "SensorHeight": height, "SensorWidth": width,
            "Shutter": "CALIBRATION_ShutterTypeUndefined",
            "ThermalAdjustmentParams": {"Params": [0] * 12},
        }

    def imu(kind):
        mixing = [0.0] * 36
        for i in (0, 16, 32):
            mixing[i] = 1.0
        return {
            "BiasTemperatureModel": [0] * 12, "BiasUncertainty": [0] * 3,
            "Id": "CALIBRATION_InertialSensorId_LSM6DSM", "MixingMatrixTemperatureModel": mixing,
            "ModelTypeMask": 16, "Noise": [0] * 6,
            "Rt": {"Rotation": [1, 0, 0, 0, 1, 0, 0, 0, 1], "Translation": [0, 0, 0]},
            "SecondOrderScaling": [0] * 9, "SensorType": kind, "TemperatureBounds": [5, 60],
            "TemperatureC": 0,
        }

    c, s = float(np.cos(0.1)), float(np.sin(0.1))
    depth_k = [0.5, 0.5, 0.49, 0.49] + ([0.5, 0.1, 0.0, 0.8, 0.2, 0.01, 0, 0, 1e-4, -1e-4]
                                        if distorted else [0] * 10)
    color_k = [0.4972, 0.5104, 0.4686, 0.6248] + ([0.5, -2.5, 1.4, 0.4, -2.3, 1.3, 0, 0, -1e-4,
                                                   6e-4] if distorted else [0] * 10)
    raw = {"CalibrationInformation": {
        "Cameras": [
            camera("CALIBRATION_CameraLocationD0", "CALIBRATION_CameraPurposeDepth", depth_k,
                   1024, 1024, [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0], 1.74),
            camera("CALIBRATION_CameraLocationPV0", "CALIBRATION_CameraPurposePhotoVideo",
                   color_k, 4096, 3072, [1, 0, 0, 0, c, s, 0, -s, c], [-0.032, -0.002, 0.004], 0),
        ],
        "InertialSensors": [imu("CALIBRATION_InertialSensorType_Gyro"),
                            imu("CALIBRATION_InertialSensorType_Accelerometer")],
        "Metadata": {"SerialId": "000000000000", "FactoryCalDate": "1/1/2020",
                     "Version": {"Major": 1, "Minor": 2}, "DeviceName": "AzureKinect-PV",
                     "Notes": "synthetic, for tests"},
    }}
    return json.dumps(raw)
