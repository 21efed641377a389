"""Training the curiosity agent: recurrent double DQN (R2D2-style) with heuristic demonstrations.

Read in this order:

* :mod:`~policy.train.config` — ``TrainConfig``, every hyperparameter with its source;
* :mod:`~policy.train.sequences` — an episode cut into fixed-length sequences with burn-in, the
  LSTM state at each start and n-step targets;
* :mod:`~policy.train.replay` — prioritised sequence replay;
* :mod:`~policy.train.learner` — the double-DQN update (burn-in, Huber TD loss, large-margin loss);
* :mod:`~policy.train.actors` and :mod:`~policy.train.workers` — ε-greedy and demonstration
  actors, in this process or in worker processes;
* :mod:`~policy.train.evaluation` — greedy validation against Random and the heuristic;
* :mod:`~policy.train.checkpoint` — the run's state on disk, resumed bit-exactly;
* :mod:`~policy.train.loop` — the phases, the metrics log, ``train()``;
* :mod:`~policy.train.export`, :mod:`~policy.train.plot` — the agent file with its card, the curves;
* :mod:`~policy.train.debug_env` — a tiny env with the same spaces, for tests;
* :mod:`~policy.train.bench` — ``curiosity bench agent``.

Nothing heavy is imported here.
"""
