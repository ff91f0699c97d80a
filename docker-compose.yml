# Written by `cell compose` from the service table in compliant_cell/services/launcher.py:
# edit that table, then run `cell compose` (a test checks this file is what it writes).
# Start: docker build --network host -t compliant-cell:0.1.0 . && docker compose up -d
# (or docker compose up --build where the default build network reaches PyPI); set CELL_ID
# in .env or the shell to name the cell, CELL_ROUTER_PORT for the host's port of the router
# (CELL_ROUTER_BIND=0.0.0.0 to publish it beyond this host). Credentials: /data/keys in the
# cell-data volume, written by the router at its first start (never commit them).
name: compliant-cell
services:
  router:
    image: compliant-cell:0.1.0
    build: .
    entrypoint: [cell]
    command: [router]
    working_dir: /data
    environment: {CELL_ID: '${CELL_ID:-default}', CELL_KEYS: /data/keys, CELL_MODE: router, CELL_LISTEN: 'tcp/0.0.0.0:7447',
      CELL_CONNECT: '${CELL_ROUTER_PEERS:-}'}
    volumes: ['cell-data:/data']
    ports: ['${CELL_ROUTER_BIND:-127.0.0.1}:${CELL_ROUTER_PORT:-7447}:7447']
    healthcheck:
      test: [CMD, cell, health, router, --connect, 'tcp/127.0.0.1:7447']
      interval: 5s
      timeout: 15s
      retries: 12
      start_period: 20s
    restart: unless-stopped
    labels: {org.compliant-cell.role: the Zenoh router every service connects to}
  sim:
    image: compliant-cell:0.1.0
    build: .
    entrypoint: [cell]
    command: [sim]
    working_dir: /data
    environment: {CELL_ID: '${CELL_ID:-default}', CELL_KEYS: /data/keys, CELL_MODE: client, CELL_CONNECT: 'tcp/router:7447',
      CELL_LISTEN: ''}
    volumes: ['cell-data:/data']
    depends_on:
      router: {condition: service_healthy}
    healthcheck:
      test: [CMD, cell, health, sim]
      interval: 5s
      timeout: 15s
      retries: 12
      start_period: 20s
    restart: unless-stopped
    labels: {org.compliant-cell.role: 'MuJoCo physics of both arms, peg and hole; the episode clock'}
  master:
    image: compliant-cell:0.1.0
    build: .
    entrypoint: [cell]
    command: [controller, --arm, master, --status-every, '1']
    working_dir: /data
    environment: {CELL_ID: '${CELL_ID:-default}', CELL_KEYS: /data/keys, CELL_MODE: client, CELL_CONNECT: 'tcp/router:7447',
      CELL_LISTEN: ''}
    volumes: ['cell-data:/data']
    depends_on:
      sim: {condition: service_healthy}
    healthcheck:
      test: [CMD, cell, health, master]
      interval: 5s
      timeout: 15s
      retries: 12
      start_period: 20s
    restart: unless-stopped
    labels: {org.compliant-cell.role: Cartesian impedance controller of the master arm}
  slave:
    image: compliant-cell:0.1.0
    build: .
    entrypoint: [cell]
    command: [controller, --arm, slave]
    working_dir: /data
    environment: {CELL_ID: '${CELL_ID:-default}', CELL_KEYS: /data/keys, CELL_MODE: client, CELL_CONNECT: 'tcp/router:7447',
      CELL_LISTEN: ''}
    volumes: ['cell-data:/data']
    depends_on:
      sim: {condition: service_healthy}
    healthcheck:
      test: [CMD, cell, health, slave]
      interval: 5s
      timeout: 15s
      retries: 12
      start_period: 20s
    restart: unless-stopped
    labels: {org.compliant-cell.role: Cartesian impedance controller of the slave arm}
  learner:
    image: compliant-cell:0.1.0
    build: .
    entrypoint: [cell]
    command: [learner]
    working_dir: /data
    environment: {CELL_ID: '${CELL_ID:-default}', CELL_KEYS: /data/keys, CELL_MODE: client, CELL_CONNECT: 'tcp/router:7447',
      CELL_LISTEN: ''}
    volumes: ['cell-data:/data']
    depends_on:
      master: {condition: service_healthy}
      slave: {condition: service_healthy}
    healthcheck:
      test: [CMD, cell, health, learner]
      interval: 5s
      timeout: 15s
      retries: 12
      start_period: 20s
    restart: unless-stopped
    labels: {org.compliant-cell.role: 'learns from each recorded demonstration, pushes the parameters
        to both arms'}
  dashboard:
    image: compliant-cell:0.1.0
    build: .
    entrypoint: [cell]
    command: [dashboard, --save, cell.rrd]
    working_dir: /data
    environment: {CELL_ID: '${CELL_ID:-default}', CELL_KEYS: /data/keys, CELL_MODE: client, CELL_CONNECT: 'tcp/router:7447',
      CELL_LISTEN: ''}
    volumes: ['cell-data:/data']
    depends_on:
      router: {condition: service_healthy}
    healthcheck:
      test: [CMD, cell, health, dashboard]
      interval: 5s
      timeout: 15s
      retries: 12
      start_period: 20s
    restart: unless-stopped
    labels: {org.compliant-cell.role: records everything to a Rerun file}
  teleop:
    image: compliant-cell:0.1.0
    build: .
    entrypoint: [cell]
    command: [demo, --join, --out, demo.arrows]
    working_dir: /data
    environment: {CELL_ID: '${CELL_ID:-default}', CELL_KEYS: /data/keys, CELL_MODE: client, CELL_CONNECT: 'tcp/router:7447',
      CELL_LISTEN: ''}
    volumes: ['cell-data:/data']
    depends_on:
      learner: {condition: service_healthy}
    restart: 'no'
    labels: {org.compliant-cell.role: 'the scripted teacher''s demonstration of the master, recorded'}
volumes:
  cell-data: {}
