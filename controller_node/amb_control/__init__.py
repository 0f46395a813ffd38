"""The AMB controller of the paper as a plain library (no ROS): one implementation, two placements.

``controller_node`` (this library's package) wraps it as the hardware-in-the-loop ROS node;
``amb-drop`` and the plant's embedded mode call the very same objects in-process (the
gz_ros2_control pattern). It needs the parameters (``amb_params``) and nothing of the plant.

Signal chain per axis (eq. 1): probe voltage v_s -> v_c = setpoint - v_s -> discrete PID
G_c -> amplifier G_a with saturation -> control current i_c (A). The power relay (the zeta
switches of eq. 6) cuts the amplifier: by default at the first sample at or after the lowest point
of the orbit, found on the synchronous component of the probe signal (``controller.cut_reference``:
the probe centre, as the paper's simulation, or the barycentre).
"""
from . import pid_compiled
from .pid import DiscretePid, PidGains
from .preload import static_control_current
from .relay import (CUT_REFERENCES, BearingConstants, PowerRelay, bearing_dynamic_stiffness,
                    lowest_point_projection, mass_centre_lead)
from .synchronous import SynchronousFit

__all__ = ["pid_compiled", "DiscretePid", "PidGains", "PowerRelay", "BearingConstants", "CUT_REFERENCES",
           "SynchronousFit", "bearing_dynamic_stiffness", "lowest_point_projection", "mass_centre_lead",
           "static_control_current"]
