"""Compiled per-sample kernels shared by every controller of the library, one module per concern.

=================  ==============================================================================
``codes``          the closed vocabularies (rules, laws, predictors, schemes, reasons) as IntEnums
``layout``         the two buffers' layout: integer slots, float sections, parameter and state slots
``common``         the compiler settings and the small arithmetic helpers
``feedforward``    the LMS / NLMS / SM-LMS 1 drive and weight update (plain or filtered-x)
``phasor``         the filtered reference from the path model's complex gain
``smc``            sliding-mode feedback and its surface
``mpsmc``          MPSMC: error state, disturbance predictors, the lines observer and parallel model
``health``         sensor health screening and the watchdog
``online_id``      online path identification: the probe, the model's step, the noise schedule
``refit``          the least-squares refit beside the loop (a resumable stage machine)
``refit_products`` the refit's matrix rows and the feedforward weights' step
``actuators``      the drive at the actuators: probe, isolation, limits
``tick``           one tick composed of the above; the one writer of the divergence flag
``siso``           the specialised SISO feedforward block loop
``blocks``         the block loops and which one a block runs
``buffers``        the Python side: building the buffers and reading them by name
``digest``         the package's source digest (numba's cache is per file; see :mod:`.digest`)
=================  ==============================================================================

Everything outside this package reads and writes a controller's buffers through :mod:`.buffers` and the
entry points re-exported here; nothing else indexes them.
"""

from __future__ import annotations

# the package's public face (the names its callers use); the modules hold the rest
from .blocks import block_loop, run_block, run_block_general  # noqa: F401
from .codes import *  # noqa: F403
from .layout import *  # noqa: F403
from .layout import _sec, _shapes, _unpack, weights_view  # noqa: F401
from .mpsmc import predict_horizon  # noqa: F401
from .noise import auxiliary_noise  # noqa: F401
from .online_id import COLUMN_MIN, PROJ_TRIGGER, PROJ_TRIGGER_ACT, SHARE_MIN, _online_model  # noqa: F401
from .phasor import PHASOR_SPAN, _phasor_reference  # noqa: F401
from .refit import RECORD_COST, REFIT_MAX_ITER, REFIT_MIN_RATIO, REFIT_TOL, _refit, _refit_slice  # noqa: F401
from .refit_products import JUMP_RIDGE  # noqa: F401
from .tick import adapt, output, path_step, update  # noqa: F401
