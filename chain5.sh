export PYTHONPATH=/work/wt-ga
PY=/work/main/.venv/bin/python
cd /work/wt-ga
$PY benchmarks/swarm_tune.py --out t22.csv --seeds 7-18 --steps 22000 --scenario boids --link 50 --tag old
