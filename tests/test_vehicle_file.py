"""Vehicle files: every error case names the file, key and value; valid variants load."""

import math

import numpy as np
import pytest

import rotoropt
from rotoropt import load_vehicle
from rotoropt.errors import VehicleError

BASE = """
name = "test-quad"
mass = 1.2
inertia = [0.011, 0.012, 0.021]

[propeller]
k_thrust = 1.1e-5
k_torque = 1.6e-7

[motor]
k_e = 0.0118
resistance = 0.12
k_df = 0.0
rotor_inertia = 2.0e-5
v_max = 16.8
"""
ROTOR = """
[[rotors]]
arm = 0.23
angle = {angle}
spin = "{spin}"
"""
SPINS = ("cw", "ccw", "cw", "ccw")
ANGLES = (45, 135, 225, 315)


def _rotors(spins=SPINS, angles=ANGLES) -> str:
    return "".join(ROTOR.format(angle=a, spin=s) for a, s in zip(angles, spins, strict=True))


def _write(tmp_path, text: str):
    path = tmp_path / "vehicle.toml"
    path.write_text(text, encoding="utf-8")
    return path


def _load(tmp_path, text: str):
    return load_vehicle(_write(tmp_path, text))


def test_the_base_file_loads_and_angles_become_radians(tmp_path):
    vehicle = _load(tmp_path, BASE + _rotors())
    assert vehicle.n_rotors == 4 and vehicle.mass == 1.2 and vehicle.gravity == 9.81
    assert [r.angle for r in vehicle.rotors] == pytest.approx([math.radians(a) for a in ANGLES])
    assert [r.spin for r in vehicle.rotors] == [1, -1, 1, -1]
    assert vehicle.rotors[0].motor.torque_constant == 0.0118  # k_tau defaults to k_e
    assert vehicle.source == str(tmp_path / "vehicle.toml")


# (replace this, by that, expected message). Each keeps the rest of the file valid.
CASES = {
    "unknown key": ("mass = 1.2", "mas = 1.2", r"mas = 1\.2: unknown key; did you mean 'mass'\?"),
    "unknown rotor key": (
        "arm = 0.23\nangle = 45",
        "arm = 0.23\nagnle = 45",
        r"rotors\[0\]\.agnle = 45: unknown key; did you mean 'angle'\?",
    ),
    "unknown motor key": (
        "resistance = 0.12",
        "resistence = 0.12",
        r"motor\.resistence = 0\.12: unknown key; did you mean 'resistance'\?",
    ),
    "missing key": ("mass = 1.2\n", "", r"missing key 'mass'"),
    "missing motor key": ("v_max = 16.8\n", "", r"missing key 'rotors\[0\]\.motor\.v_max'"),
    "wrong type": ("mass = 1.2", 'mass = "heavy"', r"mass = 'heavy': must be a number"),
    "boolean is not a number": ("mass = 1.2", "mass = true", r"mass = True: must be a number"),
    "zero mass": ("mass = 1.2", "mass = 0", r"mass = 0\.0: must be a finite positive number"),
    "negative mass": ("mass = 1.2", "mass = -1.2", r"mass = -1\.2: must be a finite positive"),
    "inertia not symmetric": (
        "inertia = [0.011, 0.012, 0.021]",
        "inertia = [[0.011, 0.001, 0], [0, 0.012, 0], [0, 0, 0.021]]",
        r"inertia = .*: must be symmetric",
    ),
    "inertia not positive definite": (
        "inertia = [0.011, 0.012, 0.021]",
        "inertia = [0.011, -0.012, 0.021]",
        r"inertia = .*: must be positive definite; its principal moments are",
    ),
    "inertia violates the triangle inequality": (
        "inertia = [0.011, 0.012, 0.021]",
        "inertia = [0.011, 0.012, 0.031]",
        r"violate the triangle inequality 0\.011 \+ 0\.012 < 0\.031; no rigid body has them",
    ),
    "inertia of the wrong shape": (
        "inertia = [0.011, 0.012, 0.021]",
        "inertia = [0.011, 0.012]",
        r"inertia = \[0\.011, 0\.012\]: must be \[Ixx, Iyy, Izz\] or a 3 x 3 nested list",
    ),
    "non-positive thrust coefficient": (
        "k_thrust = 1.1e-5",
        "k_thrust = 0.0",
        r"rotors\[0\]\.propeller\.k_thrust = 0\.0: must be a finite positive number",
    ),
    "negative torque coefficient": (
        "k_torque = 1.6e-7",
        "k_torque = -1.6e-7",
        r"rotors\[0\]\.propeller\.k_torque = -1\.6e-07: must be a finite positive number",
    ),
    "zero resistance": (
        "resistance = 0.12",
        "resistance = 0",
        r"rotors\[0\]\.motor\.resistance = 0\.0: must be a finite positive number",
    ),
    "negative friction": (
        "k_df = 0.0",
        "k_df = -1e-6",
        r"rotors\[0\]\.motor\.k_df = -1e-06: must be a finite non-negative number",
    ),
    "bad spin": (
        'spin = "cw"',
        'spin = "clockwise"',
        r"rotors\[0\]\.spin = 'clockwise': must be \"cw\" or \"ccw\" \(seen from above\)",
    ),
    "bad TOML": ("mass = 1.2", "mass = = 1.2", r"not valid TOML"),
    "unknown propeller model": (
        "k_thrust = 1.1e-5",
        'k_thrust = 1.1e-5\nmodel = "bem"',
        r"model = 'bem': must be \"quadratic\" or \"bemt\"",
    ),
    "bemt without geometry": (
        "k_thrust = 1.1e-5",
        'k_thrust = 1.1e-5\nmodel = "bemt"',
        r"propeller\.model = 'bemt': needs blade geometry",
    ),
}


@pytest.mark.parametrize("case", CASES, ids=list(CASES))
def test_error_cases(tmp_path, case):
    old, new, message = CASES[case]
    text = BASE + _rotors()
    assert old in text, case
    text = text.replace(old, new, 1)
    with pytest.raises(VehicleError, match=message) as info:
        _load(tmp_path, text)
    # Every message starts with the file it is about.
    assert str(info.value).startswith(str(tmp_path / "vehicle.toml"))


def test_fewer_than_four_rotors(tmp_path):
    text = BASE + _rotors(SPINS[:3], (0, 120, 240))
    with pytest.raises(VehicleError, match=r"rotors = '3 rotors': a multicopter needs at least 4"):
        _load(tmp_path, text)


def test_two_rotors_at_the_same_place(tmp_path):
    text = BASE + _rotors(angles=(45, 135, 225, 45))
    with pytest.raises(VehicleError, match=r"rotors\[3\] = .*is at the same place as rotors\[0\]"):
        _load(tmp_path, text)


def test_all_rotors_spinning_the_same_way_names_the_yaw_axis(tmp_path):
    text = BASE + _rotors(spins=("cw",) * 4)
    message = (
        r"the allocation matrix has rank 3 < 4: the yaw moment M_z cannot be controlled "
        r"\(all rotors spin the same way\)"
    )
    with pytest.raises(VehicleError, match=message):
        _load(tmp_path, text)


def test_rotors_in_a_line_cannot_roll(tmp_path):
    # Four rotors on the b1 axis (two ahead, two behind) give no roll moment at all; the
    # roll row is sin(180 deg) ~ 1e-16 of the others, which is zero, not a tiny authority.
    parts = _rotors(angles=(0, 180, 0, 180)).split("[[rotors]]")
    parts[3] = parts[3].replace("arm = 0.23", "arm = 0.4")
    parts[4] = parts[4].replace("arm = 0.23", "arm = 0.4")
    with pytest.raises(VehicleError, match=r"no rotor produces any roll moment M_x"):
        _load(tmp_path, BASE + "[[rotors]]".join(parts))


def test_unknown_preset_and_missing_file(tmp_path):
    with pytest.raises(VehicleError, match=r"'hummingbrd' is neither a vehicle file nor a preset; "
                       r"did you mean 'hummingbird'\?"):  # fmt: skip
        load_vehicle("hummingbrd")
    missing = tmp_path / "nowhere.toml"
    with pytest.raises(VehicleError, match=r"nowhere\.toml: no such vehicle file"):
        load_vehicle(missing)


def test_full_inertia_with_products_of_inertia(tmp_path, models):
    full = [[0.011, -0.0005, 0.0008], [-0.0005, 0.012, 0.0002], [0.0008, 0.0002, 0.021]]
    text = BASE.replace("inertia = [0.011, 0.012, 0.021]", f"inertia = {full}") + _rotors()
    vehicle = _load(tmp_path, text)
    np.testing.assert_array_equal(vehicle.inertia_matrix, full)
    model = rotoropt.Model(vehicle)
    p = model.parameters
    assert p.values[p.index("I_xz")] == 0.0008 and p.values[p.index("I_xy")] == -0.0005
    # The rate equations use the full tensor: I omega_dot = -omega x I omega (no moment).
    rates = np.array([1.0, -2.0, 0.5])
    x = np.concatenate([np.zeros(9), rates])
    xdot = np.asarray(model.dynamics(x, np.zeros(4))).ravel()
    inertia = np.array(full)
    expected = np.linalg.solve(inertia, -np.cross(rates, inertia @ rates))
    np.testing.assert_allclose(xdot[9:12], expected, rtol=1e-12)  # rounding only


def test_per_rotor_overrides(tmp_path):
    rotors = _rotors().split("[[rotors]]")
    rotors[2] += "[rotors.propeller]\nk_thrust = 2.2e-5\n[rotors.motor]\nv_max = 25.2\n"
    vehicle = _load(tmp_path, BASE + "[[rotors]]".join(rotors))
    props = [r.propeller for r in vehicle.rotors]
    assert [p.k_thrust for p in props] == [1.1e-5, 2.2e-5, 1.1e-5, 1.1e-5]
    assert all(p.k_torque == 1.6e-7 for p in props)  # the rest of the defaults stay
    assert [r.motor.v_max for r in vehicle.rotors] == [16.8, 25.2, 16.8, 16.8]
    assert all(r.motor.k_e == 0.0118 for r in vehicle.rotors)
    model = rotoropt.Model(vehicle)
    assert model.allocation[0].tolist() == [1.1e-5, 2.2e-5, 1.1e-5, 1.1e-5]


def test_optional_keys(tmp_path):
    extra = (
        'gravity = 9.78\nsource = "a paper"\ndescription = "test"\n'
        "[aero]\ndrag = [0.1, 0.2, 0.3]\nrotor_drag = 1e-4\n"
    )
    text = BASE.replace("[propeller]", extra + "[propeller]")
    text = text.replace("k_df = 0.0", "k_df = 1e-6\nk_tau = 0.012")
    text += _rotors().replace("spin", "height = 0.05\nspin")
    vehicle = _load(tmp_path, text)
    assert vehicle.gravity == 9.78 and vehicle.citation == "a paper"
    assert vehicle.aero.drag == (0.1, 0.2, 0.3) and vehicle.aero.rotor_drag == 1e-4
    motor = vehicle.rotors[0].motor
    assert motor.k_df == 1e-6 and motor.torque_constant == 0.012
    np.testing.assert_allclose(vehicle.rotors[0].position[2], -0.05)  # above the CoM: z < 0


def test_bemt_geometry_keys(tmp_path):
    geometry = (
        'model = "bemt"\ndiameter = 0.254\nchord = 0.02\nblades = 2\ntheta_75 = 12\ntwist = -10\n'
    )
    vehicle = _load(tmp_path, BASE.replace("[motor]", geometry + "[motor]") + _rotors())
    g = vehicle.rotors[0].propeller.geometry
    assert g.theta_75 == pytest.approx(math.radians(12)) and g.twist == pytest.approx(
        math.radians(-10)
    )
    assert (g.lift_slope, g.drag_coefficient, g.air_density, g.root_cutout) == (
        5.7, 0.01, 1.225, 0.15,
    )  # fmt: skip
    assert g.tip_loss is False
    lossy = _load(
        tmp_path, BASE.replace("[motor]", geometry + "tip_loss = true\n[motor]") + _rotors()
    )
    assert lossy.rotors[0].propeller.geometry.tip_loss is True
    with pytest.raises(VehicleError, match=r"propeller\.tip_loss = 1: must be true or false"):
        _load(tmp_path, BASE.replace("[motor]", geometry + "tip_loss = 1\n[motor]") + _rotors())
    both = geometry + "pitch = 0.11\n"
    with pytest.raises(VehicleError, match="give exactly one of `pitch`"):
        _load(tmp_path, BASE.replace("[motor]", both + "[motor]") + _rotors())


@pytest.mark.parametrize("name", rotoropt.preset_names())
def test_presets_cite_their_source(name):
    vehicle = load_vehicle(name)
    assert vehicle.source == f"preset:{name}" and len(vehicle.citation) > 10


@pytest.mark.parametrize("preset", rotoropt.preset_names())
def test_load_save_load_gives_the_same_vehicle(preset, tmp_path):
    # Every preset written by save_vehicle loads back to the same Vehicle. Angles go
    # through degrees and back, so they may differ by rounding of 1e-16 relative; the
    # model's parameter vector (every number the physics uses) must agree to 1e-14.
    vehicle = load_vehicle(preset)
    path = rotoropt.vehicle.save_vehicle(vehicle, tmp_path / "v.toml", comment="a\ntest")
    assert path.read_text().startswith("# a\n# test\n")
    back = load_vehicle(path)
    np.testing.assert_allclose(
        rotoropt.Model(back).parameters.values, rotoropt.Model(vehicle).parameters.values,
        rtol=1e-14,
    )  # fmt: skip
    assert back.name == vehicle.name and back.aero == vehicle.aero
    assert back.citation == vehicle.citation and back.description == vehicle.description
    assert len(back.rotors) == len(vehicle.rotors)
    for a, b in zip(back.rotors, vehicle.rotors, strict=True):
        assert a.motor == b.motor and a.spin == b.spin and a.arm == b.arm
        assert a.propeller.k_thrust == b.propeller.k_thrust
    # Written again, the text is the same: nothing drifts from one round trip to the next.
    again = rotoropt.vehicle.save_vehicle(back, tmp_path / "w.toml", comment="a\ntest")
    assert again.read_text() == path.read_text()


def test_save_vehicle_refuses_a_path_that_is_not_toml(tmp_path):
    with pytest.raises(Exception, match="toml"):
        rotoropt.vehicle.save_vehicle(load_vehicle("hummingbird"), tmp_path / "v.txt")
