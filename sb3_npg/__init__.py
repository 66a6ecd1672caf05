"""Natural policy gradient with linear and random-Fourier-feature policies for Stable-Baselines3."""

from sb3_npg.npg import NPG
from sb3_npg.policies import LinearPolicy, MlpPolicy, NPGPolicy, RFFPolicy

__version__ = "0.1.0"
__all__ = ["NPG", "LinearPolicy", "MlpPolicy", "NPGPolicy", "RFFPolicy", "__version__"]
