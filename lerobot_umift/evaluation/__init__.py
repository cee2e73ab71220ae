"""Evaluating policies in simulation: rollouts with force traces and step logs, probes of what a checkpoint
reads, small-sample statistics, and the paper-layout report of eval runs with the results page it fills."""
