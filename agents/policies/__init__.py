"""Agents as policies and controllers: an agent directory loaded as a policy and its env
(:mod:`agents.policies.load`), a trained agent as a reference controller
(:mod:`agents.policies.agent_controller`), your own policy (:mod:`agents.policies.custom`),
and the controller registry (:mod:`agents.policies.registry`)."""

from agents.policies.agent_controller import AgentController
from agents.policies.custom import policy_factory
from agents.policies.load import check_spaces, load_agent, verify_agent
from agents.policies.registry import make_residual_env, make_residual_vec_env, resolve_controller

__all__ = ["AgentController", "policy_factory", "check_spaces", "load_agent", "verify_agent", "make_residual_env",
           "make_residual_vec_env", "resolve_controller"]  # fmt: skip
