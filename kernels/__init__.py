# SPDX-License-Identifier: Apache-2.0
"""warpswarm_kernels: raw-array Warp kernels (ray casting, surrogate dynamics, proximity, losses).

Imports only ``warp`` and ``numpy`` so any Warp project can reuse it. Installed under the import name
``warpswarm_kernels`` (the source folder is ``kernels/`` at the repository root).
"""
