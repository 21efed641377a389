"""The curiosity agent and the game it learns.

``policy`` owns the Gymnasium environment that follows the paper's Algorithm 1 with its time model
and reward, the baseline policies, the recurrent dueling double-DQN agent, its replay and
training, evaluation, and the shipped checkpoints. It never imports ``hil`` and never talks to
MAVLink or Zenoh.
"""
