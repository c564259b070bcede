"""Physics building blocks: pure functions of numbers or CasADi expressions.

Each returns CasADi expressions, so the same code builds the simulation model,
trim and linearisation problems, controllers and optimisation problems.
"""

from rotoropt.physics._aero import body_drag as body_drag
from rotoropt.physics._aero import rotor_drag as rotor_drag
from rotoropt.physics._frames import euler_rates_matrix as euler_rates_matrix
from rotoropt.physics._frames import rot_x as rot_x
from rotoropt.physics._frames import rot_y as rot_y
from rotoropt.physics._frames import rot_z as rot_z
from rotoropt.physics._frames import rotation_body_from_inertial as rotation_body_from_inertial
from rotoropt.physics._frames import rotation_inertial_from_body as rotation_inertial_from_body
from rotoropt.physics._frames import skew as skew
from rotoropt.physics._frames import wrap_angle as wrap_angle
from rotoropt.physics._motor import motor_current as motor_current
from rotoropt.physics._motor import motor_speed_derivative as motor_speed_derivative
from rotoropt.physics._motor import steady_state_speed as steady_state_speed
from rotoropt.physics._motor import voltage_for_speed as voltage_for_speed
from rotoropt.physics._propeller import bemt_rotor as bemt_rotor
from rotoropt.physics._propeller import quadratic_thrust as quadratic_thrust
from rotoropt.physics._propeller import quadratic_torque as quadratic_torque
from rotoropt.physics._rigid_body import rigid_body_derivative as rigid_body_derivative
from rotoropt.physics._rotor_geometry import allocation_matrix as allocation_matrix
from rotoropt.physics._rotor_geometry import rotor_position as rotor_position
