mlflow:
  tracking_uri: sqlite:///mlflow.db   # MLflow 3's embedded default; passed explicitly everywhere
  experiment_name: treadwear
  artifact_location: null             # null: MLflow's default for a new experiment
  run_name: null                      # null: <model>-<split>
  log_model: true                     # log the trained model as an MLflow model with a signature
