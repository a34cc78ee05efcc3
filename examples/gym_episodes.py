"""Ten episodes of batbot's batting environment with a random policy, and ten with the paper's planner as the policy
(action None), on the same seeded throws: each episode's outcome, return and length.

    .venv/bin/python examples/gym_episodes.py

"batbot.core.experiments.batting_env:" in the id makes Gymnasium import the module that registers
"batbot/Batting-v0"; after `import batbot.core.experiments.batting_env`, gymnasium.make("batbot/Batting-v0") does.
"""

from __future__ import annotations

from collections import Counter

import gymnasium

ENV = "batbot.core.experiments.batting_env:batbot/Batting-v0"
EPISODES = 10


def run_episode(env: gymnasium.Env, seed: int, policy) -> tuple[str, float, int]:
    """(outcome, return, steps) of one episode on the throw of `seed`; `policy(observation)` gives each action."""
    observation, _info = env.reset(seed=seed)
    env.action_space.seed(seed)
    total, steps, over = 0.0, 0, False
    while not over:
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        total, steps, over = total + reward, steps + 1, terminated or truncated
    return str(info["outcome"]), total, steps


def main() -> None:
    env = gymnasium.make(ENV)
    policies = {"random policy": lambda _observation: env.action_space.sample(),
                "paper's planner (action None)": lambda _observation: None}
    for name, policy in policies.items():
        print(f"{name}:")
        outcomes, returns = Counter(), 0.0
        for seed in range(EPISODES):
            outcome, total, steps = run_episode(env, seed, policy)
            outcomes[outcome] += 1
            returns += total
            print(f"  seed {seed}: {outcome:<12} return {total:.1f}  ({steps} steps of 1 ms)")
        print(f"  mean return {returns / EPISODES:.2f}; outcomes {dict(outcomes)}")
    env.close()


if __name__ == "__main__":
    main()
