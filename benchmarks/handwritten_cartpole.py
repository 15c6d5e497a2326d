"""A hand-written pure-JAX cart-pole with the same equations as ``orchid_jax.make("cartpole")``.

The baseline for what MJX costs: the exact Lagrangian of a cart with a pole on a hinge,
integrated like MuJoCo's Euler (semi-implicit: velocities first, then positions with the new
velocities), with the same constants (g = 9.8, dt = 0.02, force 10 N per unit action clipped
to [-1, 1]) and the same design map:

- ``cart_mass`` m_c, ``pole_length`` L; pole mass m = 0.1 L (default density), half length
  l = L / 2;
- the pole's inertia about its centre is what ``Length`` gives the MJCF's explicit inertial
  (the rod's 1e-6 kg m^2 axial inertia keeps a cross-section second moment c = 5e-7 kg m^2
  while the length stretches): I_c = (m / m0) (c + s^2 (I0 - c)), s = L / L0, with
  I0 = 0.00833333333333333 (= m0 L0^2 / 12) and m0 = 0.1 kg, L0 = 1 m. At the default design
  (and for gym's ideal rod, c = 0) this is Gymnasium's CartPole with
  ``kinematics_integrator = "semi-implicit euler"``.

State: (x, x_dot, theta, theta_dot), theta = 0 upright, positive toward +x.

    (m_c + m) x''      + m l cos(th) th'' = F + m l sin(th) th'^2
    m l cos(th) x''    + (m l^2 + I_c) th'' = m g l sin(th)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

GRAVITY = 9.8
DT = 0.02
FORCE = 10.0
DENSITY = 0.1          # kg per m of pole
POLE_INERTIA0 = 0.00833333333333333  # MJCF diaginertia about the pole's centre, default
CROSS_SECTION = 5e-7   # half the MJCF's 1e-6 axial inertia
LENGTH0 = 1.0
MASS0 = 0.1


def pole_inertia(length):
    """Inertia of the pole about its centre, as the design map stretches the MJCF's rod."""
    s = length / LENGTH0
    mass = DENSITY * length
    return (mass / MASS0) * (CROSS_SECTION + s * s * (POLE_INERTIA0 - CROSS_SECTION))


def step(v, state, action):
    """One control step. v = (cart_mass, pole_length); action shape (1,) in [-1, 1]."""
    mc, length = v[0], v[1]
    m = DENSITY * length
    l = 0.5 * length
    j = m * l * l + pole_inertia(length)     # about the hinge
    total = mc + m
    x, xd, th, thd = state[0], state[1], state[2], state[3]
    f = FORCE * jnp.clip(action[0], -1.0, 1.0)
    c, s = jnp.cos(th), jnp.sin(th)
    b1 = f + m * l * s * thd * thd
    b2 = m * GRAVITY * l * s
    det = total * j - (m * l * c) ** 2
    xdd = (j * b1 - m * l * c * b2) / det
    thdd = (total * b2 - m * l * c * b1) / det
    xd = xd + DT * xdd
    thd = thd + DT * thdd
    return jnp.stack([x + DT * xd, xd, th + DT * thd, thd])


def rollout(v, state0, actions):
    """Observations (x, x_dot, theta, theta_dot) after each of the actions (T, 1)."""
    def body(state, a):
        state = step(v, state, a)
        return state, state

    return jax.lax.scan(body, state0, actions)[1]
