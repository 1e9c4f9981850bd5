# Retrieval recall on a synthetic venue (docs/localize.md, "Retrieval recall"), from the per-query log
# of `dnd localize --log LOG`: a query's top-k is right when it holds a database image whose centre
# is within D metres of the query's GT centre and whose optical axis is within A degrees of the
# query's. Queries with no such image in the map are left out (there is no right place to find).
# Usage: python3 scripts/retrieval_recall.py DATASET LOG D A   (needs numpy; DATASET from dnd synth)
import json
import sys

import numpy as np


def rotation(qw, qx, qy, qz):
    return np.array([
        [1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)],
        [2 * (qx * qy + qz * qw), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qx * qw)],
        [2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx * qx + qy * qy)]])


def kapture_lines(path):
    for line in open(path):
        if line.strip() and not line.startswith('#'):
            yield [field.strip() for field in line.split(',')]


def poses(sensors):
    """Image path -> (centre in world, optical axis in world) from kapture cam_from_world poses."""
    path_of = {(f[0], f[1]): f[2] for f in kapture_lines(sensors + '/records_camera.txt')}
    out = {}
    for f in kapture_lines(sensors + '/trajectories.txt'):
        cam_from_world = rotation(*map(float, f[2:6]))
        translation = np.array(list(map(float, f[6:9])))
        out[path_of[(f[0], f[1])]] = (-cam_from_world.T @ translation, cam_from_world[2])
    return out


def main():
    dataset, log, max_distance, max_angle = sys.argv[1], sys.argv[2], float(sys.argv[3]), float(sys.argv[4])
    database = poses(dataset + '/mapping/sensors')
    truth = poses(dataset + '/query_gt/sensors')

    def near(query, image):
        centre, axis = database[image]
        query_centre, query_axis = truth[query]
        angle = np.degrees(np.arccos(np.clip(axis @ query_axis, -1, 1)))
        return np.linalg.norm(centre - query_centre) <= max_distance and angle <= max_angle

    hits, judged = {1: 0, 5: 0}, 0
    for line in open(log):
        entry = json.loads(line)
        query = entry['image']
        if not any(near(query, image) for image in database):
            continue
        judged += 1
        retrieved = [r['image'] for r in entry.get('retrieved', [])]
        for k in hits:
            hits[k] += any(near(query, image) for image in retrieved[:k])
    print('%d queries with a database image within %.1f m / %.0f deg; recall@1 %d/%d, @5 %d/%d'
          % (judged, max_distance, max_angle, hits[1], judged, hits[5], judged))


if __name__ == '__main__':
    main()
