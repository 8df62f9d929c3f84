# Sourced by the load scripts (capacity.sh, soak.sh): a free loopback port for the hub, a
# temporary log directory, the processes they start ($pids) stopped and the logs removed on
# exit, and how a process joins as a peer of the hub ($join).
port="$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
hub="tcp/127.0.0.1:$port"
logs="$(mktemp -d)"
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true; wait 2>/dev/null || true; rm -rf "$logs"' EXIT
join=(--connect "$hub" --listen tcp/127.0.0.1:0)
