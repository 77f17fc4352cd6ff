# The skill that the arm's following control periods belong to ("" for none).
# header.stamp: the start of the first control period the tag applies to (the period the
# skill's first set-point is stamped for), so that the arm and the sample stream switch
# tags in the period the motion starts, however late the message arrives; 0: from when
# it is received.
Header header
string skill
