# SPDX-License-Identifier: Apache-2.0
"""Scene schema, USD authoring/loading and validation."""
