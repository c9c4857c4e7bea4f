mlflow: null
