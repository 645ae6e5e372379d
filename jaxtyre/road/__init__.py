"""Road: profiles on a uniform grid and the two-cam elliptical enveloping filter.

```python
from jaxtyre import road
p = road.cleat(height=0.0095, length=0.019)          # Profile (m)
eff = road.envelope(p, a_e, b_e, c_e, l_s)            # EffectiveRoad
w, tan_beta, dwdx = eff(x)                            # at the tread mass's x (m)
```
"""

from .envelope import EffectiveRoad, basic_curve_step, cam_height, envelope
from .grid import interp_uniform
from .profiles import (
    BUILDERS,
    DEFAULT_DX,
    Profile,
    build,
    bump,
    cleat,
    flat,
    from_csv,
    groove_height,
    groove_radius,
    rumble,
    sampled,
    step,
)

__all__ = [
    "BUILDERS",
    "DEFAULT_DX",
    "EffectiveRoad",
    "Profile",
    "basic_curve_step",
    "build",
    "bump",
    "cam_height",
    "cleat",
    "envelope",
    "flat",
    "from_csv",
    "groove_height",
    "groove_radius",
    "interp_uniform",
    "rumble",
    "sampled",
    "step",
]
