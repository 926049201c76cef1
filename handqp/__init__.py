"""handqp: quadratic-program control of multi-finger robot hands.

The first hand is the TriFingerPro (:func:`handqp.hands.trifingerpro`), the first job
the Real Robot Challenge 2021 cube-trajectory task (:mod:`handqp.rrc`). The simulator
lives in :mod:`handqp.sim`; nothing else imports MuJoCo.
"""

from handqp.errors import HandQPError
from handqp.hand_model import HandModel
from handqp.hand_state import HandState
from handqp.hands import trifingeredu, trifingerpro

__version__ = "0.1.0"

__all__ = ["HandModel", "HandQPError", "HandState", "__version__", "trifingeredu", "trifingerpro"]
