"""orchid_jax: co-design of a robot's hardware and controller on MJX (the ORCHID method).

A system, its design space and one step of its physics at a design (SI units):

>>> import jax, jax.numpy as jnp
>>> import orchid_jax
>>> orchid_jax.list_envs()
('cartpole', 'pendulum', 'mountain_car', 'balancer', 'hopper', 'half_cheetah', 'fast')
>>> env = orchid_jax.make("cartpole")
>>> env.design_space.names, env.design_space.units
(('cart_mass', 'pole_length'), ('kg', 'm'))
>>> v = jnp.array([1.5, 0.6])            # a 1.5 kg cart, a 0.6 m pole
>>> sys = jax.jit(env.system)(v)          # the mjx.Model of v (differentiable in v)
>>> state = jax.jit(env.reset)(sys, jax.random.PRNGKey(0))
>>> state = jax.jit(env.step)(sys, state, jnp.array([1.0]))
>>> state.obs.shape, bool(state.terminated)
((4,), False)
>>> "<mujoco" in env.to_mjcf(v)           # the design as MJCF, for MuJoCo and the workshop
True

Your own system is a subclass of :class:`Env` in your module: ``orchid_jax.make(
"my_module:MyRobot")`` (``--env my_module:MyRobot`` on the command line), or name it with
``orchid_jax.register("my_robot", MyRobot)`` (docs/own-robot.md).

Training is a pure function of a key; ``jax.jit(train)(key)`` compiles and runs it, and
``jax.jit(jax.vmap(train))(keys)`` is a seed sweep:

>>> from orchid_jax.train import TrainConfig, make_train
>>> cfg = TrainConfig.for_env("cartpole", total_steps=2048)
>>> cfg.num_updates, cfg.steps_per_update   # 64 environments x a window of 16 steps
(2, 1024)
>>> train = make_train(cfg)               # train(key, design_init=None) -> TrainResult

More: ``orchid_jax.brax`` (Brax's trainers on these systems), ``orchid_jax.render``
(pictures), ``python -m orchid_jax.train --help`` (the command line), docs/design.md.
"""

from orchid_jax import _logging  # noqa: F401  (silences MJX's optional-backend warnings)
from orchid_jax.design import DesignableModel, DesignSpace, Gear, Length, Mass, Mount, Radius
from orchid_jax.envs import Env, State, list_envs, make, register

__all__ = ["make", "register", "list_envs", "Env", "State", "DesignSpace", "DesignableModel",
           "Mass", "Length", "Radius", "Gear", "Mount"]

__version__ = "0.1.0"
