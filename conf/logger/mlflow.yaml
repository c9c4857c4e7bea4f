mlflow:
  tracking_uri: null   # null: $MLFLOW_TRACKING_URI, else sqlite:///mlflow.db (learn/tracking.py)
  experiment_name: treadwear
  artifact_location: null             # null: MLflow's default for a new experiment
  run_name: null                      # null: <model>-<split>
  log_model: true                     # log the trained model as an MLflow model with a signature
