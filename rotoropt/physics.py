"""Physics building blocks: pure functions of numbers or CasADi expressions.

Each returns CasADi expressions, so the same code builds the simulation model,
trim and linearisation problems, controllers and optimisation problems.
"""

from ._aero import body_drag as body_drag
from ._aero import rotor_drag as rotor_drag
from ._frames import euler_rates_matrix as euler_rates_matrix
from ._frames import rot_x as rot_x
from ._frames import rot_y as rot_y
from ._frames import rot_z as rot_z
from ._frames import rotation_body_from_inertial as rotation_body_from_inertial
from ._frames import rotation_inertial_from_body as rotation_inertial_from_body
from ._frames import skew as skew
from ._motor import motor_current as motor_current
from ._motor import motor_speed_derivative as motor_speed_derivative
from ._motor import steady_state_speed as steady_state_speed
from ._motor import voltage_for_speed as voltage_for_speed
from ._propeller import bemt_rotor as bemt_rotor
from ._propeller import quadratic_thrust as quadratic_thrust
from ._propeller import quadratic_torque as quadratic_torque
from ._rigid_body import rigid_body_derivative as rigid_body_derivative
from ._rotor_geometry import allocation_matrix as allocation_matrix
from ._rotor_geometry import rotor_position as rotor_position
