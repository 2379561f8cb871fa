"""The learning agent (paper IV-V): networks, fusion, DQN learner, epsilon-greedy policy, steering."""

from mdarqn_cli.agent.agent import Decision, DualStreamAgent
from mdarqn_cli.agent.fusion import fuse
from mdarqn_cli.agent.learner import DQNRMSprop, StreamLearner
from mdarqn_cli.agent.networks import MDARQNStream, MDQNStream, StreamOutput, make_stream
from mdarqn_cli.agent.policy import EpsilonSchedule, epsilon_greedy

__all__ = ["Decision", "DualStreamAgent", "DQNRMSprop", "EpsilonSchedule", "MDARQNStream", "MDQNStream",
           "StreamLearner", "StreamOutput", "epsilon_greedy", "fuse", "make_stream"]
