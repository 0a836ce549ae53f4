#!/usr/bin/env bash
# roslaunch <machine env-loader=...> for remote hosts (e.g. the mapper on a GPU workstation): sets
# up this checkout's environment (scripts/env.sh), then runs the command roslaunch gives it.
source "$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)/env.sh"
exec "$@"
