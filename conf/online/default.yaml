# Online receding-horizon DDP instead of a library (experiments/config.py OnlineConfig):
#   python -m experiments.run +online=default outputs=[episodes] ...
# all of the evaluate.episodes; online.first / online.count take a slice of them.
first: 0
count: null
