# Relative paths resolve against the working directory (Hydra 1.3 does not chdir).
root_dir: .
data_dir: ${paths.root_dir}/data
log_dir: ${paths.root_dir}/runs
# The run directory of this job (read in code from HydraConfig.get().runtime.output_dir).
output_dir: ${hydra:runtime.output_dir}
