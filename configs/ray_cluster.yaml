# A Ray cluster on AWS for `lerobot-sirius study --launcher=ray --storage=s3://...` (docs/study.md,
# "Without a shared disk"). An example, not run by this project: set the region, the instance types
# and the bucket, give the nodes an instance profile that may read and write the bucket, then
#   ray up configs/ray_cluster.yaml
#   ray exec configs/ray_cluster.yaml --tmux "cd lerobot-sirius && lerobot-sirius study \
#       --config_path=configs/study_paper.yaml --output_dir=study_paper --launcher=ray \
#       --ray.address=auto --ray.train_gpus=1 --storage=s3://my-bucket/study_paper"
#   ray down configs/ray_cluster.yaml
# The nodes share no disk: each stage works in $LEROBOT_SIRIUS_NODE_DIR on its node and meets the
# others through the bucket.
cluster_name: lerobot-sirius-study
max_workers: 8
idle_timeout_minutes: 10

provider:
  type: aws
  region: us-west-2
  cache_stopped_nodes: false

auth:
  ssh_user: ubuntu

available_node_types:
  # The driver only: it schedules stages, fetches their folders and writes the report.
  head:
    resources: {CPU: 0}
    node_config:
      InstanceType: m5.xlarge
      ImageId: latest_dlami
  # One stage at a time per node (4 CPUs and one GPU each at the paper's sizes); spot nodes may be
  # reclaimed, and a stage lost with its node runs again elsewhere (--ray.max_retries).
  gpu_worker:
    min_workers: 0
    max_workers: 8
    resources: {CPU: 4, GPU: 1}
    node_config:
      InstanceType: g5.xlarge
      ImageId: latest_dlami
      InstanceMarketOptions:
        MarketType: spot
      BlockDeviceMappings:
        - DeviceName: /dev/sda1
          Ebs:
            VolumeSize: 200  # working copies: about 11 GB per method stage at the paper's sizes

head_node_type: head

# The checkout this file sits in, installed the same way on every node.
file_mounts:
  ~/lerobot-sirius: .

setup_commands:
  - sudo apt-get update && sudo apt-get install -y libegl1 ffmpeg
  - pip install -e "~/lerobot-sirius[ray]" -e ~/lerobot-sirius/plugin s3fs

head_start_ray_commands:
  - ray stop
  - ray start --head --port=6379 --autoscaling-config=~/ray_bootstrap_config.yaml --num-cpus=0

# The stages' environment is set where Ray's workers start.
worker_start_ray_commands:
  - ray stop
  - >-
    MUJOCO_GL=egl HF_HUB_OFFLINE=1 LEROBOT_SIRIUS_NODE_DIR=$HOME/sirius_work
    ray start --address=$RAY_HEAD_IP:6379
