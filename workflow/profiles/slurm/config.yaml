# The workflow on a Slurm cluster (docs/studies.md, "On a cluster"):
#   pip install snakemake-executor-plugin-slurm       (on the submit host, next to snakemake)
#   snakemake --profile workflow/profiles/slurm
# Every rule declares threads, mem_mb and runtime (minutes; estimated per job from its
# case or farm, doubled on a retry); the plugin submits each job with
# sbatch --cpus-per-task={threads} --mem={mem_mb}M --time={runtime}. Needs a filesystem
# shared by the submit host and the nodes, and the stlmission CLI on the nodes' PATH (or
# `stlmission: /path/to/venv/bin/stlmission` in the config, or
# --software-deployment-method conda). profiles/default (keep-going, rerun-incomplete)
# applies as well. Without the plugin (a laptop), list the jobs and their requests with
#   snakemake --profile workflow/profiles/slurm --executor dryrun --dry-run
executor: slurm
jobs: 200                 # jobs queued or running at once
latency-wait: 60          # seconds to wait for a finished job's files on the shared filesystem
retries: 1                # a job that ran out of time or memory is resubmitted once, with 2x
max-status-checks-per-second: 1
default-resources:
  mem_mb: 1000            # for a rule without its own estimate
  runtime: 10
  # slurm_account: my_account        # site specific: uncomment and set
  # slurm_partition: short
# set-resources:          # per-rule overrides, e.g. long flights on another partition
  # simulate:
  #   slurm_partition: long
