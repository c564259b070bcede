"""PX4 ULog reading: a synthetic .ulg written here (ULog file format, PX4 dev guide) with
known signals in PX4's conventions must come back in rotoropt's (NED/FRD, ZYX Euler)."""

from __future__ import annotations

import math
import struct

import numpy as np

from rotoropt.identification import read_log
from rotoropt.identification._ulog import euler_from_quaternion


def _message(kind: str, payload: bytes) -> bytes:
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def _write_ulog(path, formats: dict[str, str], topics: dict[str, tuple[str, list[tuple]]]):
    """A minimal ULog: header, flag bits, the format messages, one subscription per topic
    and the data in time order. ``formats[name]`` is the ULog format text (nested types
    too); ``topics[name] = (struct layout, rows)``, each row starting with its timestamp."""
    out = bytearray(b"ULog\x01\x12\x35\x01" + struct.pack("<Q", 0))
    out += _message("B", bytes(16) + struct.pack("<QQQ", 0, 0, 0))
    for name, text in formats.items():
        out += _message("F", f"{name}:{text}".encode())
    for msg_id, name in enumerate(topics):
        out += _message("A", struct.pack("<BH", 0, msg_id) + name.encode())
    rows = [
        (row[0], msg_id, layout, row)
        for msg_id, (layout, data) in enumerate(topics.values())
        for row in data
    ]
    for _, msg_id, layout, row in sorted(rows, key=lambda r: (r[0], r[1])):
        out += _message("D", struct.pack("<H", msg_id) + struct.pack(layout, *row))
    path.write_bytes(bytes(out))


def _quaternion(phi, theta, psi):
    """Hamilton (w, x, y, z) of the ZYX rotation body -> NED (the textbook product)."""
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def test_quaternion_to_euler_inverts_the_zyx_product():
    angles = np.array([[0.3, -0.2, 2.5], [-1.0, 0.7, -3.0], [0.0, 0.0, 0.0]])
    q = np.array([_quaternion(*a) for a in angles])
    np.testing.assert_allclose(euler_from_quaternion(q), angles, atol=1e-12)
    # -q is the same rotation.
    np.testing.assert_allclose(euler_from_quaternion(-q), angles, atol=1e-12)


def test_synthetic_ulog_comes_back_in_rotoropt_frames(tmp_path):
    # A level vehicle heading east (psi = 90 deg) flying north at 1 m/s: in body axes that
    # is v = -1 m/s (to its left), u = 0. Topics at 250, 100 and 50 Hz, as PX4 logs them.
    t_rates = np.arange(0, 2.0, 0.004)
    t_att = np.arange(0, 2.0, 0.01)
    t_pos = np.arange(0, 2.0, 0.02)
    psi = math.pi / 2
    us = lambda t: int(round(t * 1e6)) + 1_000_000  # noqa: E731  (PX4 boots before logging)
    formats = {
        "vehicle_angular_velocity": "uint64_t timestamp;float[3] xyz;",
        "vehicle_attitude": "uint64_t timestamp;float[4] q;",
        "vehicle_local_position": "uint64_t timestamp;float x;float y;float z;float vx;"
        "float vy;float vz;",
        "esc_report": "int32_t esc_rpm;",
        "esc_status": "uint64_t timestamp;uint8_t esc_count;esc_report[4] esc;",
    }
    topics = {
        "vehicle_angular_velocity": ("<Q3f", [(us(t), 0.1, -0.2, 0.05) for t in t_rates]),
        "vehicle_attitude": ("<Q4f", [(us(t), *_quaternion(0.0, 0.0, psi)) for t in t_att]),
        "vehicle_local_position": (
            "<Q6f",
            [(us(t), 1.0 * t, 0.0, -2.0, 1.0, 0.0, 0.0) for t in t_pos],
        ),
        "esc_status": ("<QB4i", [(us(t), 4, 6000, 6100, 6200, 6300) for t in t_pos]),
    }
    _write_ulog(tmp_path / "flight.ulg", formats, topics)
    log = read_log(tmp_path / "flight.ulg", rate=50.0)
    # float32 storage: 1e-6 relative.
    np.testing.assert_allclose(log.state[:, 3:6] - [0.0, -1.0, 0.0], 0.0, atol=1e-6)
    np.testing.assert_allclose(log.state[:, 8], psi, atol=1e-6)
    np.testing.assert_allclose(log.state[:, 9:12] - [0.1, -0.2, 0.05], 0.0, atol=1e-6)
    np.testing.assert_allclose(log.state[:, 0], log.time, atol=1e-5)  # x = 1 m/s * t
    rpm = np.array([6000, 6100, 6200, 6300])
    np.testing.assert_allclose(log.rotor_speed[:-1] / (rpm * math.pi / 30), 1.0, rtol=1e-9)
