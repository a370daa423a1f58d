"""Index layout of the state vector ``S`` shared by every compiled kernel.

A kernel keeps everything that must survive between chunks in one float64 vector ``S``: a common
header (time, counters, event bookkeeping, metric integrals) followed by the kernel's own slots
from :data:`HEADER` on. Parameters live in a second vector ``P`` whose layout is the kernel's own.
Module-level integers are compile-time constants for numba.
"""

# common header of S
T = 0  #: simulated time [s]
STEP = 1  #: steps taken since reset
STATUS = 2  #: 0 running, 1 diverged (the kernel stops)
T_DIVERGED = 3  #: time of divergence [s]
CONTACT = 4  #: 0 free, 1 on the coil face, 2 on the floor (out of range)
N_CONTACT = 5  #: number of contacts with the coil face
N_FELL = 6  #: number of times the sphere left the working range
N_SAMPLES = 7  #: controller samples taken
N_SATURATED = 8  #: samples whose output hit the voltage limit
DECIM = 9  #: steps since the last recorded row
ACC_T = 10  #: time over which the metric integrals run [s]
ACC_EX = 11  #: integral of e_x^2 dt
ACC_EI = 12  #: integral of e_i^2 dt
ACC_FD = 13  #: integral of f_d^2 dt
ACC_EA = 14  #: integral of e_a^2 dt
N_EVENTS = 15  #: events written into the chunk's event buffer
RNG = 16  #: state of the noise generator (a float holding a 52-bit integer)
REF_SIN = 17  #: sin(w t) of the periodic reference at the next step (see common.reference_step)
REF_COS = 18  #: cos(w t) at the next step
REF_W = 19  #: the angular frequency w those two belong to (0: none yet)
HEADER = 20

# event kinds written by kernels into the event buffer (rows of [kind, time, value])
EV_CONTACT = 1.0  #: the sphere touched the coil face
EV_RELEASE = 2.0  #: the sphere left the coil face
EV_FELL = 3.0  #: the sphere left the working range (rests on the floor)
EV_DIVERGED = 4.0  #: a state became non-finite or beyond its limit: the run stops
EV_LAW_NOT_FINITE = 5.0  #: a student's control law gave a non-finite output (then EV_DIVERGED: the run stops)
EVENT_NAMES = {1: "contact", 2: "release", 3: "fell", 4: "diverged", 5: "law_not_finite"}
MAX_EVENTS = 256

STATUS_RUNNING = 0.0
STATUS_DIVERGED = 1.0
