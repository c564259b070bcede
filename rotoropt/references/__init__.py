"""Reference trajectories, in one namespace: ``rotoropt.references.circle(...)``.

Layer 4. The shapes (:func:`hold`, :func:`step`, :func:`waypoints`, :func:`circle`,
:func:`figure_eight`, :func:`helix`, :func:`min_snap`), what a reference asks of a vehicle
(:func:`reference_demand`, :func:`feasible_time_scale`, :class:`TimeScaled`) and the columns
of a reference row (:data:`REFERENCE_FIELDS`; by name :data:`REF_POSITION`,
:data:`REF_VELOCITY`, :data:`REF_ACCELERATION`, :data:`REF_YAW`, :data:`REF_YAW_RATE`).
See ``docs/references-and-disturbances.md``.
"""

from rotoropt.references._curves import Curve as Curve
from rotoropt.references._curves import Hold as Hold
from rotoropt.references._curves import ReferenceSamples as ReferenceSamples
from rotoropt.references._curves import Step as Step
from rotoropt.references._curves import Waypoints as Waypoints
from rotoropt.references._curves import circle as circle
from rotoropt.references._curves import figure_eight as figure_eight
from rotoropt.references._curves import helix as helix
from rotoropt.references._curves import hold as hold
from rotoropt.references._curves import step as step
from rotoropt.references._curves import waypoints as waypoints
from rotoropt.references._demand import ReferenceDemand as ReferenceDemand
from rotoropt.references._demand import TimeScaled as TimeScaled
from rotoropt.references._demand import feasible_time_scale as feasible_time_scale
from rotoropt.references._demand import reference_demand as reference_demand
from rotoropt.references._min_snap import MinSnap as MinSnap
from rotoropt.references._min_snap import min_snap as min_snap
from rotoropt.references._row import REF_ACCELERATION as REF_ACCELERATION
from rotoropt.references._row import REF_POSITION as REF_POSITION
from rotoropt.references._row import REF_VELOCITY as REF_VELOCITY
from rotoropt.references._row import REF_YAW as REF_YAW
from rotoropt.references._row import REF_YAW_RATE as REF_YAW_RATE
from rotoropt.references._row import REFERENCE_FIELDS as REFERENCE_FIELDS
