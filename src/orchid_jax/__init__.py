"""orchid_jax: co-design of a robot's hardware and controller on MJX (the ORCHID method).

Public API::

    env = orchid_jax.make("cartpole")          # also: list_envs()
    v = env.design_space.default               # SI units; .names .units .lower .upper
    sys = env.system(v)                        # mjx.Model of design v (traced)
    state = env.reset(sys, key); state = env.step(sys, state, action)
    xml = env.to_mjcf(v)                       # the design, as MJCF

    from orchid_jax import TrainConfig, make_train
    train = make_train(TrainConfig(env="cartpole"))
    result = jax.jit(train)(key)
"""

from orchid_jax import _logging  # noqa: F401  (silences MJX's optional-backend warnings)
from orchid_jax.design import DesignableModel, DesignSpace, Length, Mass
from orchid_jax.envs import Env, State, list_envs, make

__all__ = ["make", "list_envs", "Env", "State", "DesignSpace", "DesignableModel", "Mass",
           "Length"]

__version__ = "0.1.0"
