"""Example 2 of the paper: the chaotic Lorenz system, regulated to an unstable equilibrium.

ẋ₁ = σ(x₂ − x₁) + u,  ẋ₂ = −x₂ + x₁(ρ − x₃),  ẋ₃ = x₁x₂ − βx₃, with σ = 10,
ρ = 28, β = 8/3.  Φ = {1, x, x², x³, x_i x_j (i < j)} (13 bases), Q = diag(160, 160, 12),
R = 1.  Objective (paper): from x₀ drawn in [−40, 40]³, reach and hold the
unstable equilibrium x_ref = (−√72, −√72, 27).

The controller works in x̃ = x − x_ref (the paper's Section 4), so it identifies the
plant in the shifted state, where x_ref is an equilibrium and there are no constant
terms::

    ẋ̃₁ = −10 x̃₁ + 10 x̃₂ + u
    ẋ̃₂ =  x̃₁ − x̃₂ + √72 x̃₃ − x̃₁x̃₃
    ẋ̃₃ = −√72 x̃₁ − √72 x̃₂ − (8/3) x̃₃ + x̃₁x̃₂

This is the form of the paper's finite-difference column of Table 1 (0.993 x₁ +
8.483 x₃ − x₁x₃ in ẋ₂); its exact-ẋ column prints the unshifted equations.

Choices the paper leaves open: γ = 0.1; D = [−150, 150]² × [−100, 200], a box well
outside the attractor; tolerance ‖x − x_ref‖ < 0.5 held for the last second; runs of
10 s, one episode (later episodes keep the database, the model and P); no input bounds
(the paper states none).

Settings (:data:`SETTINGS`): h = 5 ms, control at 100 Hz, λ = 0.1, N_d = 400, the first
fit after 100 samples, and a multisine of peak 20 for the first second: with W = 0 the
law gives u = 0, so without it the input column is never excited (0/20 tuning seeds).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .. import bases as B
from ..settings import Exploration, FifoDatabase, Identification, SOLSettings
from .base import System

SIGMA, RHO, BETA = 10.0, 28.0, 8.0 / 3.0
X_REF = np.array([-np.sqrt(72.0), -np.sqrt(72.0), 27.0])


#: The physical parameters of :func:`dynamics`: σ, ρ, β.
PARAMETERS = {"sigma": SIGMA, "rho": RHO, "beta": BETA}


def dynamics(x, u, params=PARAMETERS):
    """The Lorenz system with u on ẋ₁, paper eq. (lorenz); ``params`` (default :data:`PARAMETERS`) gives σ, ρ, β."""
    sigma, rho, beta = params["sigma"], params["rho"], params["beta"]
    return ca.vertcat(sigma * (x[1] - x[0]) + u[0],
                      -x[1] + x[0] * (rho - x[2]),
                      x[0] * x[1] - beta * x[2])


def make_bases():
    """Φ = {1, x, x², x³, x_i x_j (i < j)}."""
    return B.constant(3) + B.linear(3) + B.power(3, 2) + B.power(3, 3) + B.cross(3)


SETTINGS = SOLSettings(h=0.005, control_every=2,
                       identification=Identification(threshold=0.1, min_samples=100),
                       database=FifoDatabase(capacity=400),
                       exploration=Exploration(amplitude=20.0, time=1.0))


def system() -> System:
    return System(
        name="lorenz", n=3, m=1, dynamics=dynamics, make_bases=make_bases,
        Q=np.diag([160.0, 160.0, 12.0]), R=np.array([1.0]), gamma=0.1, x_ref=X_REF.copy(),
        initial_low=np.full(3, -40.0), initial_high=np.full(3, 40.0),
        domain_low=np.array([-150.0, -150.0, -100.0]), domain_high=np.array([150.0, 150.0, 200.0]),
        tolerance=0.5, duration=10.0, episodes=1, settings=SETTINGS, reset_P=False,
        notes=__doc__, paper_x0=[], parameters=PARAMETERS,
        state_names=(r"$x$", r"$y$", r"$z$"),
    )
