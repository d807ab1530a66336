"""The accepted range of the stable-baselines3 methods' parameters (``study.preflight``).

stable-baselines3 refuses some values itself (PPO asserts ``batch_size > 1`` and
``n_steps * n_envs > 1``; the harness's preflight trial turns those into a message), but takes
others without a word and then learns nothing or diverges: DQN with ``batch_size=0`` trains on
empty batches, ``gradient_steps=0`` never trains, a negative learning rate climbs the loss, a
discount above 1 sums without bound; DQN with ``train_freq=0`` collects no step at all. The
ranges below are the ones each parameter has in the algorithm (the papers and SB3's own
documentation), not tuning advice; values inside them are the user's to choose.

Declared here, not in ``agents.sb3_agents``: every record's key hashes its method's module
source, so a range added there would make every committed stable-baselines3 record stale.
``frame_stack``, ``schedule_steps``, ``net_arch``, ``n_envs`` and ``actions`` are checked by the
configs themselves (``agents.sb3_agents._check_common``).
"""

from __future__ import annotations

from study.preflight import declare_limits, integer, number

__all__: list[str] = []

_SHARED = {
    "learning_rate": number(0.0, open_low=True),
    "gamma": number(0.0, 1.0),
}

declare_limits(
    ("ppo", "recurrent-ppo"),
    **_SHARED,
    n_steps=integer(1),
    batch_size=integer(2),  # SB3 asserts > 1 (advantages are normalised per minibatch)
    n_epochs=integer(1),
    gae_lambda=number(0.0, 1.0),
    ent_coef=number(0.0),
    clip_range=number(0.0, open_low=True),
)
declare_limits("recurrent-ppo", lstm_hidden_size=integer(1))
declare_limits(
    "dqn",
    **_SHARED,
    batch_size=integer(1),
    buffer_size=integer(1),
    learning_starts=integer(0),
    target_update_interval=integer(1),
    train_freq=integer(1),
    gradient_steps=integer(1, also=(-1,)),  # SB3: -1 = as many as the steps collected
    exploration_fraction=number(0.0, 1.0, open_low=True),
    exploration_final_eps=number(0.0, 1.0),
)
