# Copyright 2026 The biped_control Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.


"""The smooth step that joins the pieces of a program and blends one synergy into the next.

Numpy only: the synthesis joins the phases of the kinematic programs with it
(:mod:`biped_control.synthesis.gait`) and the function generators blend the old and the new
synergy with it at a gait change (:mod:`biped_control.blocks.schedule`), without importing the
model or MuJoCo.
"""

import numpy as np


def smoothstep(x: np.ndarray) -> np.ndarray:
    """Return the C3 septic step 35x^4 - 84x^5 + 70x^6 - 20x^7 on [0, 1] (clipped outside).

    Its first three derivatives vanish at both ends, so that pieces joined with it are C3 and
    the Fourier series of the program converges fast (coefficients ~ k^-5).
    """
    if isinstance(x, float):            # the integrators' scalar path, without numpy's overhead
        x = 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)
    else:
        x = np.clip(x, 0.0, 1.0)
    return x ** 4 * (35.0 - 84.0 * x + 70.0 * x * x - 20.0 * x ** 3)
