"""Tabular adaptive cruise control (ACC): robust situational Q-learning and exact
robust value iteration.

The smallest complete case of the method (docs/method.md; the model is stated
in docs/tabular_acc.md) and the library's exactness anchor: on a
tabular model the robust Bellman operator E3 can be iterated exactly, so the
sample-based learning rule E4 can be checked against its fixed point. The model,
its open choices and the study's results are in docs/tabular_acc.md.

Modules: ``model`` (the ACC model), ``operators`` (robust Bellman operators and
exact value iteration), ``evaluation`` (finite-horizon policy evaluation, exact
and Monte Carlo), ``qlearning`` (E4), ``study`` and ``plots`` (the study's files
and figures), ``cli`` (``python -m rsjax.tabular acc --out DIR``). Their public
names are re-exported here.
"""
from .cli import main
from .evaluation import (finite_horizon_occupancy, finite_horizon_optimal_values, finite_horizon_return,
                         finite_horizon_values, monte_carlo_returns, policy_behaviour)
from .model import (ACTIONS, CONTEXT_STEPS, ORDERS, REWARDS, SCENARIOS, ACCConfig, TabularModel, acc_config,
                    build_model, sample_index, scenario_probs, state_index, transition_matrix)
from .operators import (KINDS, VIResult, adversary_values, bellman_backup, greedy_policy, state_values,
                        uniform_policy, value_iteration)
from .qlearning import QLearningConfig, QLearningOutput, q_learning, q_learning_population
from .study import exact_study, run_acc_study, write_summary

__all__ = [
    "ACTIONS", "CONTEXT_STEPS", "SCENARIOS", "ORDERS", "KINDS", "REWARDS",
    "ACCConfig", "acc_config", "TabularModel", "state_index", "build_model", "scenario_probs",
    "transition_matrix", "sample_index",
    "state_values", "adversary_values", "bellman_backup", "VIResult", "value_iteration",
    "greedy_policy", "uniform_policy",
    "finite_horizon_values", "finite_horizon_optimal_values", "finite_horizon_occupancy",
    "policy_behaviour", "finite_horizon_return", "monte_carlo_returns",
    "QLearningConfig", "QLearningOutput", "q_learning_population", "q_learning",
    "exact_study", "run_acc_study", "write_summary", "main",
]
