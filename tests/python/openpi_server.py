"""A reference openpi policy server for vlamotor's tests.

It speaks openpi's websocket protocol with openpi-client's own msgpack-numpy codec: one
binary metadata frame on connect, then one binary reply per binary request; when the
policy raises, the traceback goes back as a text frame and the connection is closed with
code 1011, as openpi's server does. `GET /healthz` answers OK.

The dummy policy checks what it receives (LIBERO keys, image shape and dtype, state length,
prompt) and answers an action chunk that moves the TCP down 1 cm per step with the gripper
open (Bridge convention, 1 = open). Every request is appended to --log as one JSON line.

Usage: openpi_server.py --port P --log FILE [--mode ok|error|slow|latent|bad-actions]
       [--die-after N]
"""

import argparse
import asyncio
import http
import json
import os
import sys
import traceback

import numpy as np
import websockets.asyncio.server as ws_server
import websockets.frames
from openpi_client import msgpack_numpy


def check(obs):
    image = obs["observation/image"]
    wrist = obs["observation/wrist_image"]
    state = obs["observation/state"]
    prompt = obs["prompt"]
    for name, img in (("image", image), ("wrist_image", wrist)):
        if not isinstance(img, np.ndarray) or img.dtype != np.uint8 or img.shape != (224, 224, 3):
            raise ValueError(f"{name}: expected uint8 (224, 224, 3), got {getattr(img, 'dtype', type(img))} {getattr(img, 'shape', '')}")
    if not isinstance(state, np.ndarray) or state.shape != (8,):
        raise ValueError(f"state: expected 8 values, got {getattr(state, 'shape', type(state))}")
    if not isinstance(prompt, str) or not prompt:
        raise ValueError("prompt: expected a non-empty string")
    return {
        "keys": sorted(obs.keys()),
        "image": [str(image.dtype), list(image.shape)],
        "wrist_image": [str(wrist.dtype), list(wrist.shape)],
        "image_mean": float(image.mean()),
        "state": [float(v) for v in state],
        "state_dtype": str(state.dtype),
        "prompt": prompt,
    }


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--port", type=int, required=True)
    parser.add_argument("--log", required=True)
    parser.add_argument("--mode", default="ok")
    parser.add_argument("--die-after", type=int, default=0)
    args = parser.parse_args()
    served = 0

    def infer(obs):
        seen = check(obs)
        with open(args.log, "a") as f:
            f.write(json.dumps(seen) + "\n")
        if args.mode == "error":
            raise RuntimeError("the dummy policy was told to fail")
        chunk = np.zeros((10, 7), dtype=np.float32)
        chunk[:, 2] = -0.01
        chunk[:, 6] = 1.0
        reply = {"actions": chunk, "policy_timing": {"infer_ms": 0.1}}
        if args.mode == "latent":
            reply["latent"] = np.arange(16, dtype=np.float32)
        if args.mode == "bad-actions":
            reply["actions"] = np.zeros((10, 3), dtype=np.float32)
        return reply

    async def handler(websocket):
        nonlocal served
        packer = msgpack_numpy.Packer()
        await websocket.send(packer.pack({"name": "dummy", "action_horizon": 10}))
        while True:
            try:
                obs = msgpack_numpy.unpackb(await websocket.recv())
                if args.mode == "slow":
                    await asyncio.sleep(5)
                action = infer(obs)
                await websocket.send(packer.pack(action))
                served += 1
                if args.die_after and served >= args.die_after:
                    # Gone without a word, as a crashed or killed server is.
                    os._exit(3)
            except websockets.ConnectionClosed:
                break
            except Exception:
                await websocket.send(traceback.format_exc())
                await websocket.close(
                    code=websockets.frames.CloseCode.INTERNAL_ERROR,
                    reason="Internal server error. Traceback included in previous frame.",
                )
                break

    def health(connection, request):
        if request.path == "/healthz":
            return connection.respond(http.HTTPStatus.OK, "OK\n")
        return None

    async def serve():
        async with ws_server.serve(
            handler, "127.0.0.1", args.port, compression=None, max_size=None, process_request=health
        ) as server:
            print("READY", flush=True)
            await server.serve_forever()

    asyncio.run(serve())


if __name__ == "__main__":
    sys.exit(main())
